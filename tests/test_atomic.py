"""Atomic writes never replace what stands at a path with something of another kind: symlinks
are followed, devices and FIFOs written through, folders and block devices refused. Device nodes
are made under the test's own tmp_path (never the real /dev/null)."""

from __future__ import annotations

import os
import stat
import threading

import pytest

from stairloc.cli import main
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError


def test_regular_files_are_replaced_whole_and_keep_their_mode(tmp_path):
    path = tmp_path / "a" / "b.json"
    write_json_atomic(path, {"x": 1})
    assert path.read_text() == '{\n  "x": 1\n}\n'
    os.chmod(path, 0o600)
    write_bytes_atomic(path, b"new")
    assert path.read_bytes() == b"new" and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert [p.name for p in path.parent.iterdir()] == ["b.json"]   # no temporaries left
    with pytest.raises(ValueError):
        write_json_atomic(path, {"x": float("nan")})
    assert path.read_bytes() == b"new"


def test_a_symlink_is_followed_and_kept(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_bytes_atomic(link, b"through the link")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes() == b"through the link"
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "made.json")
    write_bytes_atomic(dangling, b"x")
    assert dangling.is_symlink() and (tmp_path / "made.json").read_bytes() == b"x"


def test_a_fifo_is_written_through(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_bytes_atomic(fifo, b"streamed")
    reader.join(timeout=10)
    assert got == [b"streamed"] and stat.S_ISFIFO(fifo.stat().st_mode)


def _mknod(path, kind, device) -> None:
    try:
        os.mknod(path, kind | 0o666, device)
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make device nodes here ({exc}): needs root outside a user namespace")


def test_a_character_device_is_written_through_not_replaced(tmp_path):
    null = tmp_path / "null"
    _mknod(null, stat.S_IFCHR, os.makedev(1, 3))     # the null device, under tmp_path
    write_json_atomic(null, {"x": 1})
    assert stat.S_ISCHR(null.stat().st_mode)          # still the device, not a file


def test_block_devices_folders_and_paths_below_files_are_refused(tmp_path, capsys):
    block = tmp_path / "blk"
    _mknod(block, stat.S_IFBLK, os.makedev(7, 0))
    with pytest.raises(InputError, match="is a block device"):
        write_bytes_atomic(block, b"x")
    assert stat.S_ISBLK(block.stat().st_mode)
    with pytest.raises(InputError, match="is a folder"):
        write_bytes_atomic(tmp_path, b"x")
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="a parent of it is a file"):
        write_bytes_atomic(tmp_path / "file" / "o.json", b"x")
    # The CLI: one line, exit 2.
    code = main(["synth", "--config", "indoor", "--out", str(tmp_path / "s"), "--n", "1",
                 "--no-pcd"])
    assert code == 0
    frame = tmp_path / "s"
    rgb, depth = next((frame / "rgb").glob("*.png")), next((frame / "depth").glob("*.png"))
    capsys.readouterr()
    for bad in (tmp_path, tmp_path / "file" / "o.json"):
        code = main(["localize", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics",
                     str(frame / "intrinsics.yaml"), "--json", str(bad)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("stairloc: error: ")
    # A bad --vis is found before the JSON is written: nothing half.
    out = tmp_path / "out.json"
    code = main(["localize", "--rgb", str(rgb), "--depth", str(depth), "--intrinsics",
                 str(frame / "intrinsics.yaml"), "--json", str(out), "--vis", str(tmp_path)])
    assert code == 2 and not out.exists() and "is a folder" in capsys.readouterr().err
