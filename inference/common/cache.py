"""The user cache folder (checked dataset labels, int8 self-check verdicts)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """``$STAIRLOC_CACHE_DIR``, else ``$XDG_CACHE_HOME/stairloc``, else ``~/.cache/stairloc``:
    a folder of the user's, since datasets and bundles may be read-only."""
    env = os.environ.get("STAIRLOC_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "stairloc"
