"""``stairloc export bundle``: both models, their precisions, the config and a manifest, in one
folder the robot loads with ``--bundle`` (see :mod:`stairloc.inference.bundle` for the layout).

The bundle is assembled in a temporary folder beside ``out`` and renamed into place at the end:
a failed export (bad weights, unreadable calibration images, a parity failure) leaves nothing.
"""

from __future__ import annotations

import logging
import os
import platform
import shutil
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from stairloc import __version__
from stairloc.inference.bundle import (
    DIGEST_FIELD,
    FORMAT,
    MANIFEST,
    manifest_digest,
    sha256_file,
)
from stairloc.inference.common.atomic import write_bytes_atomic, write_json_atomic
from stairloc.inference.common.errors import InputError
from stairloc.inference.config import (
    config_mapping,
    default_config_path,
    load_config,
    resolved_config_yaml,
)
from stairloc.inference.detector import YoloOnnxDetector, letterbox, postprocess
from stairloc.inference.frames import image_files, read_rgb
from stairloc.inference.lines.mlsd import MLSDOnnxLineDetector, mlsd_decode, mlsd_preprocess
from stairloc.inference.parity import match_boxes, match_segments
from stairloc.inference.self_check import (
    SELF_CHECK_FILE,
    check_detector,
    check_lines,
    detector_input,
    kinds_in,
    make_detector_references,
    make_lines_references,
    read_references,
    references_bytes,
)

log = logging.getLogger(__name__)


def read_calibration_images(folder: str | Path, limit: int = 64) -> list[np.ndarray]:
    """RGB images of a folder (sorted, at most ``limit``); InputError naming a bad one."""
    if not Path(folder).is_dir():
        raise InputError(f"--calib {folder}: no such folder")
    return [read_rgb(f) for f in image_files(folder, "--calib")[:limit]]


def _session_outputs(blob: bytes, name: str, xs: list[np.ndarray]) -> list[np.ndarray] | str:
    import onnxruntime as ort

    try:
        s = ort.InferenceSession(blob, providers=["CPUExecutionProvider"])
        return [s.run(None, {name: x})[0] for x in xs]
    except Exception as exc:  # an fp16 graph may have no CPU kernels
        return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _compare_detector(ref: list[np.ndarray], got: list[np.ndarray], conf: float) -> dict:
    n_ref = n_got = matched = 0
    score_diff = 0.0
    for r, g in zip(ref, got, strict=True):
        score_diff = max(score_diff, float(np.abs(r[0, :, 4:] - g[0, :, 4:]).max()))
        dr, dg = postprocess(r[0], conf, 0.45), postprocess(g[0], conf, 0.45)
        n_ref, n_got = n_ref + len(dr), n_got + len(dg)
        matched += match_boxes(dr.xyxy, dr.cls, dg.xyxy, dg.cls, 0.5)
    return {"images": len(ref), "detections_fp32": n_ref, "detections": n_got,
            "matched_iou50_same_class": matched, "max_abs_diff_scores": score_diff}


def _compare_lines(ref: list[np.ndarray], got: list[np.ndarray], size: int) -> dict:
    n_ref = n_got = matched = 0
    for r, g in zip(ref, got, strict=True):
        sr = mlsd_decode(r[0], (size, size))
        sg = mlsd_decode(g[0], (size, size))
        n_ref, n_got = n_ref + len(sr), n_got + len(sg)
        matched += match_segments(sr.xyxy, sg.xyxy, 2.0)
    return {"images": len(ref), "segments_fp32": n_ref, "segments": n_got,
            "matched_within_2px": matched}


def _detector_inputs(images: list[np.ndarray], size: int) -> list[np.ndarray]:
    """The detector's inputs (1, 3, size, size) float32 of RGB images, as the runtime makes
    them (letterbox, /255): for calibration and parity."""
    return [detector_input(letterbox(im, size)[0]) for im in images]


@dataclass
class _DetectorPart:
    """The detector's share of a bundle: files, model entries, parity, manifest section."""

    files: dict[str, bytes]
    models: dict[str, str]
    parity: dict
    manifest: dict
    img: int
    dynamic: bool
    card: Path | None = None   # the source bundle's model card, when copied from one
    #: The source bundle's detector self-check references, when copied from one.
    self_check: dict[str, np.ndarray] | None = None


def _detector_from_checkpoint(detector: str | Path, img: int | None, dynamic: bool, int8: bool,
                              half: bool, images: list[np.ndarray], conf: float
                              ) -> _DetectorPart:
    """Export, simplify and quantise a checkpoint's detector, with its parity report."""
    from stairloc.export.detector import build_detector_onnx
    from stairloc.export.precision import quantize_int8, simplify, to_fp16
    from stairloc.training.checkpoint import load_detector

    _, info = load_detector(detector)
    det_img = int(img or info.get("img") or 640)
    det_inputs = _detector_inputs(images, det_img)
    det_blob, det_report, torch_det = build_detector_onnx(
        detector, det_img, dynamic, np.concatenate(det_inputs) if det_inputs else None)
    det_blob = simplify(det_blob)
    files: dict[str, bytes] = {"detector.onnx": det_blob}
    parity: dict = {"fp32": {
        "torch_vs_onnxruntime": {"max_abs_diff_scores": det_report.max_abs_diff_scores,
                                 "max_abs_diff_boxes_px": det_report.max_abs_diff_boxes_px,
                                 "candidates_agree": True,
                                 "detections": det_report.detections}}}
    if det_report.float64_check is not None:
        parity["fp32"]["torch_vs_onnxruntime"]["against_float64"] = {
            "torch_fp32": det_report.float64_check[0],
            "onnxruntime": det_report.float64_check[1]}
    models = {"fp32": "detector.onnx"}
    ref_det = _session_outputs(det_blob, "images", det_inputs) if det_inputs else []
    if isinstance(ref_det, str):
        raise InputError(f"the simplified detector does not run: {ref_det}")
    if ref_det:  # the simplified graph against torch on the calibration images
        import torch

        with torch.no_grad():
            t_out = [torch_det(torch.from_numpy(x)).numpy() for x in det_inputs]
        parity["fp32"]["simplified_vs_torch"] = _compare_detector(t_out, ref_det, conf)
    if int8:
        blob = quantize_int8(det_blob, "images", det_inputs, float_head_convs=3)
        files["detector.int8.onnx"] = blob
        models["int8"] = "detector.int8.onnx"
        got = _session_outputs(blob, "images", det_inputs)
        parity["int8"] = (_compare_detector(ref_det, got, conf)
                          if not isinstance(got, str) else {"error": got})
    if half:
        blob = to_fp16(det_blob)
        files["detector.fp16.onnx"] = blob
        models["fp16"] = "detector.fp16.onnx"
        got = _session_outputs(blob, "images", det_inputs[:2]) if det_inputs else []
        parity["fp16"] = (
            {"runs_on_cpu": False, "error": got} if isinstance(got, str) else
            {"runs_on_cpu": True, **(_compare_detector(ref_det[:2], got, conf) if got else {})})
    section = {"names": list(torch_det.names), "imgsz": det_img, "dynamic": dynamic,
               "stride": [int(v) for v in torch_det.detect.stride.tolist()],
               "anchors_px": (torch_det.detect.anchors
                              * torch_det.detect.stride.view(-1, 1, 1)).tolist(),
               "normalisation": "RGB letterbox (114), /255",
               "training_data": info.get("data"), "epochs": info.get("epochs"),
               "pretrained": info.get("pretrained"), "metrics": info.get("metrics")}
    return _DetectorPart(files, models, parity, section, det_img, dynamic)


def _detector_from_bundle(root: Path, img: int | None, dynamic: bool, half: bool,
                          requantize: bool = False, images: list[np.ndarray] | None = None,
                          conf: float = 0.25) -> _DetectorPart:
    """The detector files of an existing bundle, verified, as they are (every precision); with
    ``requantize``, its int8 model made anew from its fp32 one on ``images`` (after a change of
    the int8 recipe), with that parity measured again."""
    import json

    from stairloc.inference.bundle import read_manifest, verify_files

    given = [flag for flag, on in (("--img", img), ("--dynamic", dynamic), ("--half", half)) if on]
    if given:
        raise InputError(f"--detector {root}: a bundle's detector is copied as exported; "
                         f"{', '.join(given)} need a checkpoint (.pt)")
    manifest = read_manifest(root)
    verify_files(root, manifest)
    models = dict(manifest["models"].get("detector") or {})
    if not models:
        raise InputError(f"--detector {root}: the bundle has no detector")
    files = {name: (root / name).read_bytes() for name in models.values()}
    parity = json.loads((root / "parity.json").read_text()).get("detector", {}) \
        if (root / "parity.json").is_file() else {}
    section = {**manifest["detector"], "copied_from_bundle": manifest.get("name", root.name)}
    if requantize:
        from stairloc.export.precision import quantize_int8

        if "fp32" not in models:
            raise InputError(f"--detector {root}: --requantize needs the bundle's fp32 detector")
        size = int(section["imgsz"])
        inputs = _detector_inputs(images or [], size)
        fp32 = files[models["fp32"]]
        files.pop(models.get("int8", ""), None)
        models["int8"] = "detector.int8.onnx"
        files["detector.int8.onnx"] = quantize_int8(fp32, "images", inputs, float_head_convs=3)
        ref = _session_outputs(fp32, "images", inputs)
        got = _session_outputs(files["detector.int8.onnx"], "images", inputs)
        parity["int8"] = (_compare_detector(ref, got, conf) if not isinstance(got, str)
                          and not isinstance(ref, str) else {"error": got})
        section["int8_requantized"] = True
    card = root / "MODEL_CARD.md"
    refs = None
    if SELF_CHECK_FILE in manifest["files"] and not requantize:
        refs = {k: v for k, v in read_references(root / SELF_CHECK_FILE).items()
                if k.startswith("detector_")} or None
    return _DetectorPart(files, models, parity, section, int(section["imgsz"]),
                         bool(section.get("dynamic")), card if card.is_file() else None, refs)


def export_bundle(detector: str | Path, out: str | Path, mlsd: str | Path | None = None,
                  img: int | None = None, int8: bool = False, calib: str | Path | None = None,
                  half: bool = False, dynamic: bool = False, config: str | Path | None = None,
                  extra_files: dict[str, Path] | None = None, requantize: bool = False) -> dict:
    """Build the bundle; returns its manifest.

    ``detector``: a checkpoint (.pt), exported here, or an existing bundle's folder, whose
    detector models (every precision) are copied as they are, e.g. to add M-LSD to the default
    bundle. ``int8`` / ``half`` then apply to M-LSD only, and ``requantize`` (with ``int8``)
    makes the copied detector's int8 model anew from its fp32 one."""
    out = Path(out)
    if int8 and not calib:
        raise InputError("--int8 needs --calib IMAGES_DIR (static quantisation is calibrated)")
    config_path = Path(config) if config else default_config_path()
    pipeline_cfg = load_config(config_path)  # a bad config fails first
    conf = pipeline_cfg.detector.conf_threshold
    images = read_calibration_images(calib) if calib else []
    if requantize and not (Path(detector).is_dir() and int8):
        raise InputError("--requantize: re-makes a bundle's int8 detector: give a bundle as "
                         "--detector, and --int8 --calib")
    if Path(detector).is_dir():
        det = _detector_from_bundle(Path(detector), img, dynamic, half, requantize, images, conf)
    else:
        det = _detector_from_checkpoint(detector, img, dynamic, int8, half, images, conf)
    files = dict(det.files)
    parity: dict = {"detector": det.parity}
    models: dict = {"detector": det.models, "lines": {"backend": "lsd"}}

    mlsd_meta = None
    if mlsd:
        mlsd_meta = _add_mlsd(mlsd, images, int8, half, files, models, parity,
                              pipeline_cfg.lines.mlsd)
    self_check = _self_check(files, det, images, conf, pipeline_cfg.lines.mlsd, parity)
    if self_check:
        files[SELF_CHECK_FILE] = references_bytes(self_check)
    # Every model must load in this onnxruntime before the bundle is written.
    for name, blob in files.items():
        if name.startswith("detector"):
            YoloOnnxDetector(blob, input_size=None if det.dynamic else det.img)
        elif name.startswith("mlsd"):
            MLSDOnnxLineDetector(blob)

    manifest = _manifest(out.name, models, det, mlsd_meta, pipeline_cfg, self_check)
    extra = dict(extra_files or {})
    if det.card is not None:
        extra.setdefault("MODEL_CARD.md", det.card)
    return _write_bundle(out, files, resolved_config_yaml(pipeline_cfg, config_path.name), parity,
                         manifest, extra)


def _add_mlsd(weights: str | Path, images: list, int8: bool, half: bool, files: dict,
              models: dict, parity: dict, mlsd_cfg) -> dict:
    """Export the official M-LSD-tiny into ``files`` with its int8 / fp16 variants, recording
    them in ``models`` and their parity in ``parity``; its manifest entry. The model takes any
    multiple of 32: exported and checked against torch at the published 512; int8 calibrated on
    each image at the smallest and the largest input the pipeline gives it
    (``lines.mlsd.min_input_size``, ``input_size``) and compared at the largest."""
    from stairloc.export.mlsd import build_mlsd_onnx
    from stairloc.export.precision import quantize_int8, simplify, to_fp16

    blob, rep = build_mlsd_onnx(weights, 512, out="mlsd.onnx", dynamic=True)
    blob = simplify(blob)
    files["mlsd.onnx"] = blob
    sizes = sorted({min(mlsd_cfg.min_input_size, mlsd_cfg.input_size), mlsd_cfg.input_size})
    models["lines"] = {"backend": "mlsd", "fp32": "mlsd.onnx", "input_size": "dynamic"}
    parity["lines"] = {"fp32": {"torch_vs_onnxruntime": {
        "input_size": 512, "max_abs_diff": rep.max_abs_diff, "relative_diff": rep.relative_diff,
        "segments_torch": rep.segments_torch, "segments_onnx": rep.segments_onnx}}}
    size = sizes[-1]
    line_inputs = [mlsd_preprocess(im, size) for im in images]
    calib_inputs = [mlsd_preprocess(im, s) for im in images for s in sizes]
    ref_lines = _session_outputs(blob, "image", line_inputs) if line_inputs else []
    if int8:
        q = quantize_int8(blob, "image", calib_inputs, float_head_convs=1)
        files["mlsd.int8.onnx"] = q
        models["lines"]["int8"] = "mlsd.int8.onnx"
        got = _session_outputs(q, "image", line_inputs)
        parity["lines"]["int8"] = (_compare_lines(ref_lines, got, size)
                                   if not isinstance(got, str) else {"error": got})
    if half:
        h = to_fp16(blob)
        files["mlsd.fp16.onnx"] = h
        models["lines"]["fp16"] = "mlsd.fp16.onnx"
        got = _session_outputs(h, "image", line_inputs[:2]) if line_inputs else []
        parity["lines"]["fp16"] = ({"runs_on_cpu": False, "error": got}
                                   if isinstance(got, str) else {"runs_on_cpu": True})
    return {"source_weights": Path(weights).name, "license": "Apache-2.0 (M-LSD, NAVER)"}


def _manifest(name: str, models: dict, det, mlsd_meta: dict | None, pipeline_cfg,
              self_check) -> dict:
    """The bundle's manifest (its files and digest are added as it is written)."""
    import onnx
    import onnxruntime
    import torch

    # The default precision: int8 where both models have it (LSD runs at any precision).
    lines = models["lines"]
    both = set(models["detector"]) & (set(lines) if lines.get("backend") == "mlsd"
                                      else set(models["detector"]))
    return {
        "format": FORMAT, "version": 2, "name": name,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "default_precision": "int8" if "int8" in both else "fp32",
        "models": models,
        "detector": det.manifest,
        "lines": mlsd_meta or {"backend": "lsd (OpenCV LineSegmentDetector, no weights)"},
        "pipeline_config_file": "pipeline.yaml",
        "pipeline_config": config_mapping(pipeline_cfg),
        "self_check": ({"file": SELF_CHECK_FILE, "kinds": kinds_in(self_check)}
                       if self_check else None),
        "versions": {"stairloc": __version__, "onnx_opset": 18, "onnx": onnx.__version__,
                     "onnxruntime": onnxruntime.__version__, "torch": torch.__version__,
                     "python": platform.python_version()},
        "files": {},
    }


def _self_check(files: dict[str, bytes], det: _DetectorPart, images: list[np.ndarray],
                conf: float, mlsd_cfg, parity: dict) -> dict[str, np.ndarray]:
    """The int8 self-check references (:mod:`stairloc.inference.self_check`) for each model
    with an int8 version: a copied detector's own (its fp32 model is the same), else made
    from the fp32 model on the calibration images. The check itself runs here too, and
    its result on the build machine goes into ``parity``."""
    import onnxruntime as ort

    def runner(blob: bytes):
        s = ort.InferenceSession(blob, providers=["CPUExecutionProvider"])
        name = s.get_inputs()[0].name
        return lambda x: s.run(None, {name: x})[0]

    arrays: dict[str, np.ndarray] = {}
    if "detector.int8.onnx" in files:
        if det.self_check:  # a copied detector keeps its references, as its files
            arrays.update(det.self_check)
        elif images:
            arrays.update(make_detector_references(
                runner(files["detector.onnx"]), [letterbox(im, det.img)[0] for im in images],
                conf))
    if "mlsd.int8.onnx" in files and images:
        arrays.update(make_lines_references(runner(files["mlsd.onnx"]), images,
                                            mlsd_cfg.input_size, mlsd_cfg))
    for kind in kinds_in(arrays):
        model = "detector.int8.onnx" if kind == "detector" else "mlsd.int8.onnx"
        check = check_detector if kind == "detector" else check_lines
        result = check(runner(files[model]), arrays, "int8")
        section = parity.setdefault(kind, {}).setdefault("int8", {})
        section["self_check_on_build_machine"] = {
            "reference": result.reference, "found": result.found, "recalled": result.recalled,
            "confirmed": result.confirmed, "min_match": result.min_match,
            "passed": result.passed}
        if not result.passed:
            log.warning("the int8 %s fails its own self-check on this machine (%s)", kind,
                        result.summary())
    return arrays


def _write_bundle(out: Path, files: dict[str, bytes], config_yaml: str, parity: dict,
                  manifest: dict, extra: dict[str, Path]) -> dict:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        for name, blob in files.items():
            write_bytes_atomic(tmp / name, blob)
        write_bytes_atomic(tmp / "pipeline.yaml", config_yaml.encode())
        write_json_atomic(tmp / "parity.json", parity)
        for name, src in extra.items():
            shutil.copyfile(src, tmp / name)
        for path in sorted(tmp.iterdir()):
            manifest["files"][path.name] = {"sha256": sha256_file(path),
                                            "bytes": path.stat().st_size}
        manifest[DIGEST_FIELD] = manifest_digest(manifest)
        write_json_atomic(tmp / MANIFEST, manifest)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp made it private
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("bundle %s: %s", out, ", ".join(f"{k} ({v['bytes'] / 1e6:.1f} MB)"
                                             for k, v in manifest["files"].items()))
    return manifest


def bundle_summary(manifest: dict) -> str:
    total = sum(v["bytes"] for v in manifest["files"].values()) / 1e6
    return (f"{len(manifest['files'])} files, {total:.1f} MB; detector "
            f"{'/'.join(manifest['models']['detector'])}, lines "
            f"{manifest['models']['lines'].get('backend')}; default precision "
            f"{manifest['default_precision']}")

