"""Deployable bundles: a folder of ONNX models, the pipeline config and a checksummed manifest.

Layout (written by ``stairloc export bundle``)::

    BUNDLE/manifest.json      format, versions, models per precision, every file's sha256
    BUNDLE/pipeline.yaml      the pipeline config the bundle was made with
    BUNDLE/detector.onnx      stair detector, fp32 (also detector.int8.onnx, detector.fp16.onnx)
    BUNDLE/mlsd.onnx          M-LSD lines (optional; without it the bundle uses LSD)
    BUNDLE/parity.json        torch vs onnxruntime (and int8 vs fp32) on the calibration images
    BUNDLE/self_check.npz     a few calibration images with the fp32 models' outputs (version 2)

Loading verifies the manifest's own digest (version 2), every listed file's size and checksum,
that no file leads outside the bundle (symlinks included), and refuses a tampered, incomplete or
mismatched bundle with a one-line error; the runtimes then check each model's kind. Before a
version-2 bundle's int8 models first run on a machine, they are checked against the fp32
outputs in ``self_check.npz`` (:mod:`stairloc.inference.self_check`); where they disagree, the
bundle runs at fp32 with one warning, or is refused when int8 was asked for by name.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from stairloc.inference.common.errors import ModelFormatError

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
#: Manifest versions this package reads (2 adds the int8 self-check and the manifest's digest).
MANIFEST_VERSIONS = (1, 2)
DIGEST_FIELD = "manifest_sha256"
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
    version = manifest.get("version", 1)
    if version not in MANIFEST_VERSIONS:
        raise _fail(root, f"{MANIFEST} version {version!r}: this stairloc reads versions "
                          f"{', '.join(map(str, MANIFEST_VERSIONS))} (a newer stairloc made it?)")
    if not isinstance(manifest.get("files"), dict) or not isinstance(manifest.get("models"), dict):
        raise _fail(root, f"{MANIFEST} lacks 'files' or 'models'")
    if version >= 2:
        recorded = manifest.get(DIGEST_FIELD)
        if recorded is None:
            raise _fail(root, f"{MANIFEST} (version {version}) lacks its {DIGEST_FIELD}: it was "
                              "edited by hand or cut short")
        if recorded != manifest_digest(manifest):
            raise _fail(root, f"{MANIFEST} does not match its own {DIGEST_FIELD}: it was "
                              "changed after export")
    _check_shapes(root, manifest)
    return manifest


def manifest_digest(manifest: dict) -> str:
    """sha256 of the manifest's canonical JSON (sorted keys, no spaces) without the digest
    field. It catches a manifest edited by hand, truncated or mixed up with another bundle's;
    not a determined attacker, who can recompute it (a signature would be needed for that)."""
    body = {k: v for k, v in manifest.items() if k != DIGEST_FIELD}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _check_shapes(root: Path, manifest: dict) -> None:
    """Types of the fields the loader uses, and that a bundle built with a detector lists it."""
    for name, entry in manifest["files"].items():
        if not (isinstance(name, str) and name and isinstance(entry, dict)
                and isinstance(entry.get("sha256"), str) and isinstance(entry.get("bytes"), int)):
            raise _fail(root, f"{MANIFEST}: files.{name}: expected {{\"sha256\": text, \"bytes\": "
                              "integer}")
    for kind, entry in manifest["models"].items():
        if not isinstance(entry, dict) or not all(isinstance(v, (str, int)) or v is None
                                                  for v in entry.values()):
            raise _fail(root, f"{MANIFEST}: models.{kind}: expected a mapping of precision to "
                              "file name")
    if isinstance(manifest.get("detector"), dict) and not manifest["models"].get("detector"):
        raise _fail(root, f"{MANIFEST} describes a detector but lists no detector model: the "
                          "bundle lost a model it was built with")


def verify_files(root: Path, manifest: dict) -> None:
    """Every file the manifest lists exists with its size and sha256."""
    real_root = root.resolve()
    for name, entry in manifest["files"].items():
        path = root / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise _fail(root, f"{MANIFEST} lists a path outside the bundle: {name}")
        if not path.is_file():
            raise _fail(root, f"missing {name} (listed in {MANIFEST}): the bundle is incomplete")
        # Names are checked as text above; a symlink inside the bundle could still lead out.
        if not path.resolve().is_relative_to(real_root):
            raise _fail(root, f"{name} is a link to {path.resolve()}, outside the bundle")
        if path.stat().st_size != entry.get("bytes"):
            raise _fail(root, f"{name} has {path.stat().st_size} bytes, the manifest says "
                              f"{entry.get('bytes')}: the file was changed or cut short")
        if sha256_file(path) != entry.get("sha256"):
            raise _fail(root, f"{name}: checksum mismatch (the file was changed after export)")


def load_bundle(root: str | Path, precision: str | None = None, check_int8: bool = True
                ) -> Bundle:
    """Verify a bundle and pick its models for ``precision`` (default: the bundle's own).

    With ``check_int8``, int8 models are self-checked on this CPU first (the verdict cached):
    when they fail, the bundle's fp32 models are picked with a warning, or, when ``precision``
    named int8, ModelFormatError is raised. Where int8 is only the bundle's default (no
    ``precision``) and runs no faster than fp32 on this CPU
    (:func:`~stairloc.inference.self_check.int8_pays`), fp32 is picked."""
    root = Path(root)
    manifest = read_manifest(root)
    verify_files(root, manifest)
    bundle = _pick(root, manifest, precision or manifest.get("default_precision", "fp32"))
    if bundle.precision == "int8" and check_int8 and manifest.get("self_check"):
        from stairloc.inference.self_check import int8_pays, speed_summary

        parity = int8_parity(bundle)
        failed = [r for r in parity if not r.passed]
        if failed:
            why = "; ".join(r.summary() for r in failed)
            if precision == "int8":
                raise _fail(root, f"its int8 models disagree with fp32 on this CPU ({why}): "
                                  "run it at fp32, or export its int8 models anew")
            log.warning("bundle %s: int8 disagrees with fp32 on this CPU (%s): running fp32",
                        root, why)
            return _pick(root, manifest, "fp32")
        if precision is None and int8_pays(parity) is False:
            log.info("bundle %s: int8 is not faster than fp32 on this CPU (%s): running fp32 "
                     "(--precision int8 runs int8)", root, speed_summary(parity))
            return _pick(root, manifest, "fp32")
    return bundle


def int8_parity(bundle: Bundle) -> list:
    """The self-check of ``bundle``'s int8 models on this CPU (cached; see
    :mod:`stairloc.inference.self_check`): one ModelParity per checked model."""
    from stairloc.inference.self_check import SELF_CHECK_FILE, cached_verdict

    if SELF_CHECK_FILE not in bundle.manifest["files"]:
        raise _fail(bundle.root, f"{MANIFEST} has a self_check section but lists no "
                                 f"{SELF_CHECK_FILE}")
    return cached_verdict(bundle.root, (bundle.root / MANIFEST).read_bytes(),
                          bundle_models(_pick(bundle.root, bundle.manifest, "int8")),
                          bundle_models(_pick(bundle.root, bundle.manifest, "fp32")))


def bundle_models(bundle: Bundle) -> dict[str, Path]:
    """The ONNX models (kind -> file) of a picked bundle; LSD has none."""
    models = {"detector": bundle.detector,
              "lines": None if bundle.lines == "lsd" else Path(bundle.lines)}
    return {k: v for k, v in models.items() if v is not None}


def _pick(root: Path, manifest: dict, precision: str) -> Bundle:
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
                              "stairloc export bundle "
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
