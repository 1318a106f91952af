"""Shared test helpers: the ../shared folder (skipped with the reason when absent) and frames."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("STAIRLOC_SHARED", REPO.parent / "shared"))


@pytest.fixture(autouse=True)
def _user_cache(tmp_path, monkeypatch):
    """Every test its own user cache folder (checked labels, int8 self-check verdicts), never
    the user's: a cached verdict or label list cannot leak from one test into another."""
    monkeypatch.setenv("STAIRLOC_CACHE_DIR", str(tmp_path / "user-cache"))


def pytest_configure(config):
    """Session- and module-scoped fixtures run before the per-test folder is set: give them a
    throw-away cache folder too."""
    import tempfile

    os.environ["STAIRLOC_CACHE_DIR"] = tempfile.mkdtemp(prefix="stairloc-test-cache-")


def shared_path(*parts: str) -> Path:
    """A file under ../shared, or skip the test saying which file is missing."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"needs {path} (the shared weights/references are not on this machine)")
    return path


#: Parity with a reference implementation: within this fraction of the output's own range. An
#: absolute bound breaks on CPUs whose kernels sum in another order (AVX2 vs AVX-512: 3e-3 on
#: M-LSD maps reaching 113), while a 0.1% change of any one weight tensor moves every tested
#: output by more than 7e-4 of its range (tests check that the bound still catches that).
REFERENCE_RTOL = 1e-4


def reference_error(out, ref) -> float:
    """Largest deviation of ``out`` from ``ref`` as a fraction of ``max |ref|``."""
    import numpy as np

    ref = np.asarray(ref, dtype=np.float64)
    return float(np.abs(np.asarray(out, dtype=np.float64) - ref).max() / np.abs(ref).max())


def write_frame_files(folder: Path, frame) -> list[str]:
    """A rendered frame as the files ``stairloc localize`` reads: ``rgb.png``, ``depth.png``
    (uint16 mm) and ``cam.yaml`` in ``folder``; returns their ``--rgb/--depth/--intrinsics``
    arguments."""
    import cv2
    import numpy as np
    import yaml

    cv2.imwrite(str(folder / "rgb.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / "depth.png"), np.round(frame.depth * 1000).astype(np.uint16))
    i = frame.intrinsics
    (folder / "cam.yaml").write_text(yaml.safe_dump(
        {"fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height}))
    return ["--rgb", str(folder / "rgb.png"), "--depth", str(folder / "depth.png"),
            "--intrinsics", str(folder / "cam.yaml")]


def one_line_error(capsys, code: int = 2) -> str:
    """The CLI's user-error contract: exit 2, one ``stairloc: error: ...`` line, no traceback;
    returns the line."""
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("stairloc: error: "), err
    return lines[0]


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


@pytest.fixture(scope="session")
def mlsd_dynamic_onnx(tmp_path_factory, mlsd_weights) -> Path:
    """The official M-LSD-tiny exported once per test session with a dynamic input size."""
    pytest.importorskip("torch")
    from stairloc.export.mlsd import export_mlsd

    out = tmp_path_factory.mktemp("mlsd") / "mlsd_tiny_dynamic.onnx"
    export_mlsd(mlsd_weights, out, dynamic=True)
    return out
