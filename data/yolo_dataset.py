"""YOLO-format detection datasets: ``data.yaml``, label checking, a safe label cache.

Paths resolve as Ultralytics and Roboflow users expect: ``path`` (relative to the YAML's folder,
default that folder) is the root; ``train``/``val``/``test`` are folders of images, ``.txt``
lists of images, or lists of either, relative to the root; an entry starting with ``../`` that
does not exist is also tried without it (Roboflow exports write ``../train/images`` beside the
YAML). Labels live in the matching ``labels`` folder: ``.../images/x.jpg`` -> ``.../labels/x.txt``,
one ``class cx cy w h`` row per box, normalised to [0, 1] (polygon rows are reduced to their box).

Every label is checked; bad boxes, images and files are skipped and reported with names and
counts, never silently. The checked labels are cached as JSON (nothing in it can run code) in the
user's cache folder, keyed by every file's size and modification time. ``labels.cache`` pickles
that other tools leave beside datasets are never read.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from stairloc.inference.common.atomic import write_json_atomic
from stairloc.inference.common.cache import cache_dir
from stairloc.inference.common.errors import ConfigError, InputError
from stairloc.inference.common.yamlfile import read_yaml_mapping
from stairloc.inference.frames import IMAGE_SUFFIXES

log = logging.getLogger(__name__)

SPLIT_KEYS = {"train": "train", "val": "val", "valid": "val", "test": "test"}
_CACHE_VERSION = 1
#: Boxes narrower or lower than this (fraction of the image side) are degenerate.
_MIN_SIDE = 1e-4


@dataclass(frozen=True)
class DataSpec:
    """A dataset description: the YAML it came from, its root, class names, split entries."""

    yaml_path: Path
    root: Path
    names: list[str]
    splits: dict[str, list[str]]

    @property
    def nc(self) -> int:
        return len(self.names)


def _names_from(data: dict, source: str) -> list[str]:
    names = data.get("names")
    nc = data.get("nc")
    if nc is not None and (isinstance(nc, bool) or not isinstance(nc, int) or nc < 1):
        raise ConfigError(f"{source}: nc: expected a positive whole number of classes, got "
                          f"{nc!r}")
    if names is None:
        if nc is None:
            raise ConfigError(f"{source}: missing 'names' (the class names) and 'nc'")
        names = [f"class{i}" for i in range(nc)]
    if isinstance(names, dict):
        try:
            keys = sorted(int(k) for k in names)
        except (TypeError, ValueError):
            raise ConfigError(f"{source}: names: expected integer keys 0..n-1") from None
        if keys != list(range(len(keys))):
            raise ConfigError(f"{source}: names: expected keys 0..{len(keys) - 1}, got {keys}")
        names = [names[k] if k in names else names[str(k)] for k in keys]
    if not isinstance(names, list) or not names:
        raise ConfigError(f"{source}: names: expected a non-empty list of class names")
    if nc is not None and int(nc) != len(names):
        raise ConfigError(f"{source}: nc is {nc} but names lists {len(names)} classes")
    return [str(n) for n in names]


def load_data_yaml(path: str | Path) -> DataSpec:
    """Parse a ``data.yaml``; ConfigError naming the field when it is incomplete."""
    yaml_path = Path(path)
    data = read_yaml_mapping(yaml_path, "a dataset", ConfigError)
    source = str(yaml_path)
    names = _names_from(data, source)
    path_value = data.get("path")
    if path_value is not None and not isinstance(path_value, str):
        raise ConfigError(f"{source}: path: expected the dataset's root folder as a path, got "
                          f"{path_value!r}")
    root = Path(path_value or ".")
    if not root.is_absolute():
        root = (yaml_path.parent / root).resolve()
    splits: dict[str, list[str]] = {}
    for key, split in SPLIT_KEYS.items():
        value = data.get(key)
        if value is None:
            continue
        entries = value if isinstance(value, list) else [value]
        if not all(isinstance(e, str) and e for e in entries):
            raise ConfigError(f"{source}: {key}: expected a path or a list of paths")
        splits[split] = [str(e) for e in entries]
    if "train" not in splits and "val" not in splits:
        raise ConfigError(f"{source}: missing 'train' and 'val' (folders or lists of images)")
    return DataSpec(yaml_path, root, names, splits)


def resolve_entry(root: Path, entry: str) -> Path | None:
    """A split entry as a path, with Roboflow's ``../`` fallback; None when neither exists."""
    p = Path(entry)
    candidates = [p] if p.is_absolute() else [root / p]
    if entry.startswith("../"):
        candidates.append(root / entry[3:])
    for c in candidates:
        if c.exists():
            return c.resolve()
    return None


def split_images(spec: DataSpec, split: str) -> list[Path]:
    """Image files of one split, sorted; InputError when the split is absent, missing or empty."""
    if split not in spec.splits:
        raise InputError(f"{spec.yaml_path}: no '{split}' split (it lists "
                         f"{', '.join(spec.splits) or 'none'})")
    images: list[Path] = []
    for entry in spec.splits[split]:
        path = resolve_entry(spec.root, entry)
        if path is None:
            raise InputError(f"{spec.yaml_path}: {split}: {entry} does not exist "
                             f"(resolved against {spec.root})")
        if path.is_dir():
            images.extend(p for p in sorted(path.rglob("*")) if p.suffix.lower() in IMAGE_SUFFIXES)
        elif path.suffix == ".txt":
            root = spec.root.resolve()
            for number, line in enumerate(path.read_text().splitlines(), 1):
                line = line.strip()
                if line:
                    q = Path(line)
                    image = (q if q.is_absolute() else path.parent / q).resolve()
                    # A list stays inside its dataset, as a bundle stays inside its folder.
                    if not image.is_relative_to(root):
                        raise InputError(f"{path}: line {number}: {line} lies outside the "
                                         f"dataset root {root} (move the images under it, or "
                                         "set 'path:' to a folder above both)")
                    images.append(image)
        else:
            images.append(path)
    if not images:
        raise InputError(f"{spec.yaml_path}: {split}: no images in {', '.join(spec.splits[split])}")
    return images


def label_path(image: Path) -> Path:
    """``.../images/x.jpg`` -> ``.../labels/x.txt`` (the last ``images`` folder is swapped)."""
    parts = list(image.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            break
    return Path(*parts).with_suffix(".txt")


@dataclass
class LabelReport:
    """What label checking found: counts per problem and example file names."""

    images: int = 0
    boxes: int = 0
    problems: Counter = field(default_factory=Counter)
    examples: dict[str, list[str]] = field(default_factory=dict)

    def add(self, problem: str, file: Path | str, n: int = 1) -> None:
        self.problems[problem] += n
        ex = self.examples.setdefault(problem, [])
        if len(ex) < 5:
            ex.append(Path(file).name)

    def lines(self) -> list[str]:
        out = []
        for problem, n in sorted(self.problems.items()):
            ex = self.examples.get(problem, [])
            more = " ..." if n > len(ex) else ""
            out.append(f"{n} {problem}: {', '.join(ex)}{more}")
        return out

    def as_dict(self) -> dict:
        return {"images": self.images, "boxes": self.boxes, "problems": dict(self.problems),
                "examples": self.examples}


@dataclass(frozen=True)
class LabeledImage:
    """One usable image: its file, size (w, h) and boxes (n, 5) ``class cx cy w h`` normalised."""

    path: Path
    size: tuple[int, int]
    boxes: np.ndarray


def _image_ok(path: Path) -> tuple[tuple[int, int] | None, str | None]:
    try:
        raw = path.read_bytes()
    except OSError:
        return None, "unreadable images"
    if path.suffix.lower() in (".jpg", ".jpeg") and not raw.rstrip(b"\0").endswith(b"\xff\xd9"):
        return None, "truncated JPEG images"
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        return None, "corrupt images"
    if min(img.shape[:2]) < 2:
        return None, "images smaller than 2 px"
    return (img.shape[1], img.shape[0]), None


def _check_label_rows(text: str, nc: int, file: Path, report: LabelReport) -> np.ndarray:
    rows: list[tuple[float, ...]] = []
    for line in text.splitlines():
        vals = line.split()
        if not vals:
            continue
        try:
            nums = [float(v) for v in vals]
        except ValueError:
            report.add("label rows that are not numbers", file)
            continue
        if len(nums) == 5:
            c, cx, cy, w, h = nums
        elif len(nums) >= 7 and len(nums) % 2 == 1:  # polygon: class x1 y1 x2 y2 ...
            xy = np.asarray(nums[1:]).reshape(-1, 2)
            (x0, y0), (x1, y1) = xy.min(0), xy.max(0)
            c, cx, cy, w, h = nums[0], (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
        else:
            report.add("label rows without 5 values", file)
            continue
        if not np.all(np.isfinite(nums)):
            report.add("label rows with NaN or infinity", file)
            continue
        if c != int(c) or not 0 <= c < nc:
            report.add(f"boxes with a class id outside 0..{nc - 1}", file)
            continue
        if w < _MIN_SIDE or h < _MIN_SIDE:
            report.add("degenerate boxes (zero or negative width or height)", file)
            continue
        eps = 1e-6
        if (cx - w / 2 < -eps or cy - h / 2 < -eps or cx + w / 2 > 1 + eps
                or cy + h / 2 > 1 + eps):
            report.add("boxes outside the image (coordinates not in [0, 1])", file)
            continue
        row = (int(c), cx, cy, w, h)
        if any(np.allclose(row, r, atol=1e-7) for r in rows):
            report.add("duplicate boxes (removed)", file)
            continue
        rows.append(row)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 5)


def _fingerprint(images: list[Path], nc: int) -> str:
    h = hashlib.sha256(f"v{_CACHE_VERSION} nc={nc}".encode())
    for img in images:
        for p in (img, label_path(img)):
            try:
                st = p.stat()
                h.update(f"{p}|{st.st_size}|{st.st_mtime_ns}\n".encode())
            except OSError:
                h.update(f"{p}|missing\n".encode())
    return h.hexdigest()


def check_split(spec: DataSpec, split: str, use_cache: bool = True
                ) -> tuple[list[LabeledImage], LabelReport]:
    """Every image and label of a split, checked; bad items skipped and counted in the report."""
    images = split_images(spec, split)
    key = _fingerprint(images, spec.nc)
    cache_file = cache_dir() / "labels" / f"{key[:32]}.json"
    if use_cache and cache_file.is_file():
        try:
            cached = json.loads(cache_file.read_text())
            if cached.get("fingerprint") == key:
                return _from_cache(cached)
        except (OSError, ValueError, KeyError, TypeError):
            log.info("ignoring unreadable label cache %s", cache_file)
    report = LabelReport()
    items: list[LabeledImage] = []
    seen: set[Path] = set()
    for img in images:
        if img in seen:
            report.add("images listed twice (used once)", img)
            continue
        seen.add(img)
        size, problem = _image_ok(img)
        if problem:
            report.add(problem, img)
            continue
        lab = label_path(img)
        if lab.is_file():
            try:
                text = lab.read_text()
            except (OSError, UnicodeDecodeError):
                report.add("unreadable label files", lab)
                text = ""
            boxes = _check_label_rows(text, spec.nc, lab, report)
        else:
            report.add("images without a label file (used as background)", img)
            boxes = np.zeros((0, 5))
        items.append(LabeledImage(img, size, boxes))
    report.images, report.boxes = len(items), int(sum(len(i.boxes) for i in items))
    if not items:
        raise InputError(f"{spec.yaml_path}: {split}: none of {len(images)} images is usable "
                         f"({'; '.join(report.lines())})")
    if use_cache:
        try:
            write_json_atomic(cache_file, _to_cache(key, items, report))
        except OSError as exc:
            log.warning("could not write the label cache %s: %s", cache_file, exc)
    return items, report


def _to_cache(key: str, items: list[LabeledImage], report: LabelReport) -> dict:
    return {"fingerprint": key, "version": _CACHE_VERSION, "report": report.as_dict(),
            "items": [{"path": str(i.path), "size": list(i.size),
                       "boxes": i.boxes.tolist()} for i in items]}


def _from_cache(cached: dict) -> tuple[list[LabeledImage], LabelReport]:
    items = [LabeledImage(Path(i["path"]), (int(i["size"][0]), int(i["size"][1])),
                          np.asarray(i["boxes"], dtype=np.float64).reshape(-1, 5))
             for i in cached["items"]]
    r = cached["report"]
    report = LabelReport(r["images"], r["boxes"], Counter(r["problems"]), r["examples"])
    return items, report
