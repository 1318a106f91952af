"""Pascal VOC XML and COCO JSON annotations -> a YOLO-format dataset (``labels/`` + data.yaml).

Images are not copied: the new dataset's ``images`` folder links to them (or copies where links
are not possible). Boxes are converted to normalised ``class cx cy w h`` and clipped to the image;
objects of unknown classes, boxes without area and missing images are skipped and reported.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from stairloc.data.yolo_dataset import LabelReport
from stairloc.inference.common.atomic import write_bytes_atomic
from stairloc.inference.common.errors import InputError

log = logging.getLogger(__name__)


def _yolo_row(cls: int, x0: float, y0: float, x1: float, y1: float, w: int, h: int) -> str | None:
    x0, x1 = max(0.0, min(x0, w)), max(0.0, min(x1, w))
    y0, y1 = max(0.0, min(y0, h)), max(0.0, min(y1, h))
    if x1 - x0 < 1e-3 or y1 - y0 < 1e-3:
        return None
    return (f"{cls} {(x0 + x1) / 2 / w:.6f} {(y0 + y1) / 2 / h:.6f} "
            f"{(x1 - x0) / w:.6f} {(y1 - y0) / h:.6f}")


def _link_image(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.exists() or dst.is_symlink():
        dst.unlink()
    try:
        os.symlink(src.resolve(), dst)
    except OSError:
        shutil.copy2(src, dst)


def _write_dataset(out: Path, split: str, labels: dict[str, tuple[Path, list[str]]],
                   names: list[str]) -> Path:
    for stem, (image, rows) in labels.items():
        _link_image(image, out / split / "images" / f"{stem}{image.suffix}")
        write_bytes_atomic(out / split / "labels" / f"{stem}.txt",
                           ("\n".join(rows) + ("\n" if rows else "")).encode())
    data = {"path": ".", split: f"{split}/images", "nc": len(names), "names": names}
    yaml_path = out / "data.yaml"
    if yaml_path.is_file():  # add this split to an existing conversion
        old = yaml.safe_load(yaml_path.read_text()) or {}
        if old.get("names") not in (None, names):
            raise InputError(f"{yaml_path}: has classes {old.get('names')}, this conversion "
                             f"{names}: use another --out")
        data = {**old, **data}
    write_bytes_atomic(yaml_path, yaml.safe_dump(data, sort_keys=False).encode())
    return yaml_path


def import_voc(xml_dir: str | Path, image_dir: str | Path, out: str | Path,
               names: list[str] | None = None, split: str = "train"
               ) -> tuple[Path, LabelReport]:
    """Pascal VOC ``Annotations/*.xml`` -> YOLO labels. Class names: ``names`` in that order, or
    every name found, sorted."""
    xml_dir, image_dir, out = Path(xml_dir), Path(image_dir), Path(out)
    files = sorted(xml_dir.glob("*.xml"))
    if not files:
        raise InputError(f"{xml_dir}: no .xml annotation files")
    report = LabelReport()
    parsed = []
    for f in files:
        try:
            root = ET.parse(f).getroot()
        except ET.ParseError as exc:
            report.add(f"unreadable XML files ({exc.msg})", f)
            continue
        parsed.append((f, root))
    found = sorted({(o.findtext("name") or "").strip() for _, r in parsed
                    for o in r.iter("object")} - {""})
    names = list(names) if names else found
    index = {n: i for i, n in enumerate(names)}
    labels: dict[str, tuple[Path, list[str]]] = {}
    for f, root in parsed:
        fname = root.findtext("filename") or f.stem + ".jpg"
        image = image_dir / fname
        if not image.is_file():
            candidates = sorted(image_dir.glob(f"{Path(fname).stem}.*"))
            if not candidates:
                report.add("annotations whose image is missing", f)
                continue
            image = candidates[0]
        try:
            w = int(float(root.findtext("size/width") or 0))
            h = int(float(root.findtext("size/height") or 0))
        except ValueError:
            w = h = 0
        if w <= 0 or h <= 0:
            report.add("annotations without an image size", f)
            continue
        rows = _voc_rows(root, f, index, w, h, report)
        labels[image.stem] = (image, rows)
        report.boxes += len(rows)
    report.images = len(labels)
    if not labels:
        raise InputError(f"{xml_dir}: no usable annotations ({'; '.join(report.lines())})")
    return _write_dataset(out, split, labels, names), report


def _voc_rows(root, f: Path, index: dict[str, int], w: int, h: int, report: LabelReport
              ) -> list[str]:
    """The YOLO label rows of one VOC annotation's objects (an image ``w`` x ``h`` pixels);
    objects of other classes, without a numeric box or without area go into ``report``."""
    rows = []
    for obj in root.iter("object"):
        name = (obj.findtext("name") or "").strip()
        if name not in index:
            report.add("objects of classes not in --names (skipped)", f)
            continue
        try:
            box = [float(obj.findtext(f"bndbox/{k}")) for k in ("xmin", "ymin", "xmax", "ymax")]
        except (TypeError, ValueError):
            report.add("objects without a numeric bndbox", f)
            continue
        # VOC pixel coordinates are 1-based and inclusive.
        row = _yolo_row(index[name], box[0] - 1, box[1] - 1, box[2], box[3], w, h)
        if row is None:
            report.add("boxes without area (skipped)", f)
            continue
        rows.append(row)
    return rows


def import_coco(json_path: str | Path, image_dir: str | Path, out: str | Path,
                split: str = "train") -> tuple[Path, LabelReport]:
    """COCO ``instances.json`` -> YOLO labels; category ids are renumbered 0..n-1 in id order."""
    json_path, image_dir, out = Path(json_path), Path(image_dir), Path(out)
    try:
        coco = json.loads(json_path.read_text())
        images = {im["id"]: im for im in coco["images"]}
        cats = sorted(coco["categories"], key=lambda c: c["id"])
        anns = coco.get("annotations", [])
    except FileNotFoundError:
        raise InputError(f"{json_path}: no such file") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{json_path}: not a COCO detection file (needs images and categories: "
                         f"{exc})") from None
    names = [str(c["name"]) for c in cats]
    index = {c["id"]: i for i, c in enumerate(cats)}
    report = LabelReport()
    rows: dict[int, list[str]] = {i: [] for i in images}
    for a in anns:
        im = images.get(a.get("image_id"))
        if im is None or a.get("category_id") not in index:
            report.add("annotations of unknown images or categories", json_path)
            continue
        if a.get("iscrowd"):
            report.add("crowd annotations (skipped)", im["file_name"])
            continue
        x, y, w, h = a["bbox"]
        row = _yolo_row(index[a["category_id"]], x, y, x + w, y + h, im["width"], im["height"])
        if row is None:
            report.add("boxes without area (skipped)", im["file_name"])
            continue
        rows[im["id"]].append(row)
    labels: dict[str, tuple[Path, list[str]]] = {}
    for i, im in images.items():
        image = image_dir / im["file_name"]
        if not image.is_file():
            report.add("images listed but missing", im["file_name"])
            continue
        labels[Path(im["file_name"]).stem] = (image, rows[i])
        report.boxes += len(rows[i])
    report.images = len(labels)
    if not labels:
        raise InputError(f"{json_path}: none of its images is in {image_dir}")
    return _write_dataset(out, split, labels, names), report
