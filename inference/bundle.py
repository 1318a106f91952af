"""Deployable bundles: a folder of ONNX models, the pipeline config and a checksummed manifest.

Layout (written by ``stairloc export bundle``)::

    BUNDLE/manifest.json      format, versions, models per precision, every file's sha256
    BUNDLE/pipeline.yaml      the pipeline config the bundle was made with
    BUNDLE/detector.onnx      stair detector, fp32 (also detector.int8.onnx, detector.fp16.onnx)
    BUNDLE/mlsd.onnx          M-LSD lines (optional; without it the bundle uses LSD)
    BUNDLE/parity.json        torch vs onnxruntime (and int8 vs fp32) on the calibration images

Loading verifies every listed file's size and checksum and refuses a tampered, incomplete or
mismatched bundle with a one-line error; the runtimes then check each model's kind.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from stairloc.inference.common.errors import ModelFormatError

MANIFEST = "manifest.json"
FORMAT = "stairloc-bundle"
PRECISIONS = ("fp32", "int8", "fp16")
#: The ``stairloc_model`` metadata each model of a bundle must carry.
MODEL_KINDS = {"detector": "yolov5_detector", "lines": "mlsd_tiny"}


#: Where the project's default bundle lives inside the package (``make models`` writes it).
DEFAULT_BUNDLE = Path(__file__).resolve().parents[1] / "bundles" / "default"


def default_bundle() -> Path | None:
    """The packaged default bundle, or None when this install has none."""
    return DEFAULT_BUNDLE if (DEFAULT_BUNDLE / MANIFEST).is_file() else None


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class Bundle:
    """A verified bundle: its folder, manifest and the files chosen for one precision."""

    root: Path
    manifest: dict
    precision: str
    detector: Path | None
    lines: str                  # "lsd" or the path of an M-LSD ONNX file
    config: Path


def _fail(root: Path, message: str) -> ModelFormatError:
    return ModelFormatError(f"bundle {root}: {message}")


def read_manifest(root: str | Path) -> dict:
    root = Path(root)
    path = root / MANIFEST
    if not root.is_dir():
        raise _fail(root, "no such folder")
    if not path.is_file():
        raise _fail(root, f"no {MANIFEST} (not a stairloc bundle, or an incomplete one)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(root, f"{MANIFEST} is not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise _fail(root, f"{MANIFEST} is not a {FORMAT} manifest")
    if not isinstance(manifest.get("files"), dict) or not isinstance(manifest.get("models"), dict):
        raise _fail(root, f"{MANIFEST} lacks 'files' or 'models'")
    return manifest


def verify_files(root: Path, manifest: dict) -> None:
    """Every file the manifest lists exists with its size and sha256."""
    for name, entry in manifest["files"].items():
        path = root / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise _fail(root, f"{MANIFEST} lists a path outside the bundle: {name}")
        if not path.is_file():
            raise _fail(root, f"missing {name} (listed in {MANIFEST}): the bundle is incomplete")
        if path.stat().st_size != entry.get("bytes"):
            raise _fail(root, f"{name} has {path.stat().st_size} bytes, the manifest says "
                              f"{entry.get('bytes')}: the file was changed or cut short")
        if sha256_file(path) != entry.get("sha256"):
            raise _fail(root, f"{name}: checksum mismatch (the file was changed after export)")


def load_bundle(root: str | Path, precision: str | None = None) -> Bundle:
    """Verify a bundle and pick its models for ``precision`` (default: the bundle's own)."""
    root = Path(root)
    manifest = read_manifest(root)
    verify_files(root, manifest)
    precision = precision or manifest.get("default_precision", "fp32")
    if precision not in PRECISIONS:
        raise _fail(root, f"precision {precision!r}: expected one of {', '.join(PRECISIONS)}")
    models = manifest["models"]
    listed = set(manifest["files"])

    def pick(kind: str) -> Path | None:
        entry = models.get(kind)
        if not entry or entry.get("backend") == "lsd":
            return None
        name = entry.get(precision)
        if name is None:
            have = ", ".join(p for p in PRECISIONS if p in entry)
            raise _fail(root, f"no {precision} {kind} model (it has {have}); re-export with "
                              f"{'--int8' if precision == 'int8' else '--half'}")
        if name not in listed:
            raise _fail(root, f"{kind} model {name} is not in the manifest's files")
        return root / name

    config = manifest.get("pipeline_config_file", "pipeline.yaml")
    if config not in listed:
        raise _fail(root, f"the pipeline config {config} is not in the manifest's files")
    lines = pick("lines")
    return Bundle(root, manifest, precision, pick("detector"),
                  "lsd" if lines is None else str(lines), root / config)


def check_model_kind(session, kind: str, path: Path) -> None:
    """The model's ``stairloc_model`` metadata names the kind the bundle says it is."""
    from stairloc.inference.onnx_session import metadata

    found = metadata(session).get("stairloc_model")
    if found != MODEL_KINDS[kind]:
        raise ModelFormatError(f"{path}: the bundle lists it as the {kind}, but it is "
                               f"{found or 'not a stairloc model'} (expected {MODEL_KINDS[kind]})")
