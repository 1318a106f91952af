"""Atomic file writes: a reader sees the old file or the whole new one, never half of it; and
what stands at the path is never replaced by something of another kind.

- A regular file (or a new path) is written to a temporary file beside it, then renamed over it.
- A symbolic link is followed: the file it points to is written the same way, the link stays.
- A character device or a FIFO (``/dev/null``, ``/dev/stdout`` in a pipe) is written through;
  renaming over it would put a regular file in its place (as root, in ``/dev``).
- A folder, a block device or a socket is refused with an :class:`~.errors.InputError`, and so
  is a path below a file.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stairloc.inference.common.errors import InputError


def _target(path: Path) -> tuple[Path, os.stat_result | None]:
    """Where the bytes go (symlinks followed) and what stands there now (None: nothing)."""
    real = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        return real, os.stat(real)
    except FileNotFoundError:
        return real, None
    except NotADirectoryError:
        raise InputError(f"{path}: a parent of it is a file, not a folder") from None


def _refuse(path: Path, st: os.stat_result | None) -> None:
    if st is not None and not (stat.S_ISREG(st.st_mode) or stat.S_ISCHR(st.st_mode)
                               or stat.S_ISFIFO(st.st_mode)):
        kind = ("a folder" if stat.S_ISDIR(st.st_mode) else
                "a block device" if stat.S_ISBLK(st.st_mode) else "not a regular file")
        raise InputError(f"{path}: is {kind}; expected a file path to write")


def check_output_path(path: str | Path, flag: str | None = None) -> Path:
    """``path`` if :func:`write_bytes_atomic` can write there, else its InputError now: a
    command checks every output before its work, so that none is written half. ``flag``: the
    command's option that named it, put in front of the message."""
    path = Path(path)
    try:
        target, st = _target(path)
        _refuse(path, st)
        parent = target.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise InputError(f"{path}: a parent of it is a file, not a folder")
    except InputError as exc:
        if flag is None:
            raise
        raise InputError(f"{flag} {exc}") from None
    return path


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring); returns ``path``."""
    path = Path(path)
    target, st = _target(path)
    _refuse(path, st)
    if st is not None and not stat.S_ISREG(st.st_mode):
        with open(target, "wb") as fh:  # a device or pipe: written through, kept as it is
            fh.write(data)
        return path
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{path}: a parent of it is a file, not a folder") from None
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _final_mode(st))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _final_mode(st: os.stat_result | None) -> int:
    """An existing file keeps its permissions; a new one gets the umask's."""
    if st is not None:
        return stat.S_IMODE(st.st_mode)
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[str]:
    """A temporary file name beside ``path`` for a writer that needs a name (a video writer):
    moved onto ``path`` when the block ends without an error, removed when it raises."""
    path = Path(path)
    target, st = _target(path)
    _refuse(path, st)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{path}: a parent of it is a file, not a folder") from None
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix,
                               dir=target.parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _final_mode(st))
        os.replace(tmp, target)
    finally:
        Path(tmp).unlink(missing_ok=True)


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """JSON with ``allow_nan=False``: a NaN or infinity in ``obj`` is a bug, never written."""
    text = json.dumps(obj, indent=2, allow_nan=False) + "\n"
    return write_bytes_atomic(path, text.encode("utf-8"))
