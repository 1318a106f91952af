"""Shared test helpers: the ../shared folder (skipped with the reason when absent) and frames."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("STAIRLOC_SHARED", REPO.parent / "shared"))


def shared_path(*parts: str) -> Path:
    """A file under ../shared, or skip the test saying which file is missing."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"needs {path} (the shared weights/references are not on this machine)")
    return path


@pytest.fixture(scope="session")
def mlsd_weights() -> Path:
    return shared_path("weights", "mlsd_tiny_512_fp32.pth")


@pytest.fixture(scope="session")
def mlsd_reference() -> Path:
    return shared_path("reference", "mlsd_tiny_512_ref.npz")


@pytest.fixture(scope="session")
def mlsd_onnx(tmp_path_factory, mlsd_weights) -> Path:
    """The official M-LSD-tiny exported once per test session."""
    pytest.importorskip("torch")
    from stairloc.export.mlsd import export_mlsd

    out = tmp_path_factory.mktemp("mlsd") / "mlsd_tiny_512.onnx"
    export_mlsd(mlsd_weights, out)
    return out
