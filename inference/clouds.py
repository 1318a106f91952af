"""Point clouds as depth: reading PCD and PLY files (and writing both), and turning a cloud in the
camera frame into the aligned depth image the pipeline takes.

Points are in the camera frame (OpenCV optical: x right, y down, z forward), metres. An
*organised* cloud (a PCD with HEIGHT > 1) holds one point per pixel, row by row, NaN where the
sensor has none; its pixel grid gives the depth image directly and, when no intrinsics are
given, its own pinhole intrinsics (fitted: u = fx x/z + cx, v = fy y/z + cy over its points, as
the shared Kinect frames' were). An *unorganised* cloud (any PLY, a PCD with HEIGHT 1) is
projected through given intrinsics, the nearest point kept per pixel.

PCD: DATA ascii or binary, any FIELDS with x y z among them (binary_compressed is refused with a
way out). PLY: format ascii or binary little / big endian, the vertex element first, with x y z
properties.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stairloc.inference.common.errors import InputError
from stairloc.inference.geometry.camera import Intrinsics

CLOUD_SUFFIXES = (".pcd", ".ply")
#: The fitted intrinsics of an organised cloud must reproduce its pixel grid within this (px).
MAX_FIT_RESIDUAL_PX = 0.5

_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4",
              ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("U", 8): "u8", ("I", 8): "i8"}
_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}


@dataclass(frozen=True)
class Cloud:
    """Points (N, 3) in the camera frame, metres, NaN where a pixel has none; ``shape`` (H, W)
    of an organised cloud (N = H * W, row-major), else None."""

    points: np.ndarray
    shape: tuple[int, int] | None

    @property
    def organised(self) -> bool:
        return self.shape is not None


def is_cloud(path: str | Path) -> bool:
    return Path(path).suffix.lower() in CLOUD_SUFFIXES


def pcd_bytes(points: np.ndarray, shape: tuple[int, int] | None = None,
              colours: np.ndarray | None = None) -> bytes:
    """A binary PCD v0.7 file of float32 x y z points (metres); ``shape`` (H, W) makes it
    organised; ``colours`` (N, 3) uint8 RGB adds PCL's packed ``rgb`` field."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    height, width = shape if shape is not None else (1, len(pts))
    if height * width != len(pts):
        raise ValueError(f"shape {shape} does not hold {len(pts)} points")
    if colours is None:
        fields, body = ("x y z", "4 4 4", "F F F", "1 1 1"), pts.tobytes()
    else:
        rgb = np.asarray(colours, dtype=np.uint32).reshape(-1, 3)
        packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
        table = np.zeros(len(pts), dtype=[("xyz", "<f4", (3,)), ("rgb", "<u4")])
        table["xyz"], table["rgb"] = pts, packed
        fields, body = ("x y z rgb", "4 4 4 4", "F F F F", "1 1 1 1"), table.tobytes()
    header = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
              f"FIELDS {fields[0]}\nSIZE {fields[1]}\nTYPE {fields[2]}\nCOUNT {fields[3]}\n"
              f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\n"
              "DATA binary\n")
    return header.encode("ascii") + body


def ply_bytes(points: np.ndarray, colours: np.ndarray | None = None) -> bytes:
    """A binary little-endian PLY file of float32 x y z vertices (metres), with uchar red green
    blue where ``colours`` (N, 3) uint8 RGB is given."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    props = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colours is not None:
        props += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    table = np.zeros(len(pts), dtype=props)
    table["x"], table["y"], table["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if colours is not None:
        rgb = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
        table["red"], table["green"], table["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    names = {"<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(pts)}"]
    header += [f"property {names[t]} {n}" for n, t in props] + ["end_header"]
    return ("\n".join(header) + "\n").encode("ascii") + table.tobytes()


def cloud_bytes(path: str | Path, points: np.ndarray, colours: np.ndarray | None = None
                ) -> bytes:
    """:func:`pcd_bytes` or :func:`ply_bytes`, by ``path``'s suffix (.pcd, .ply)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".pcd":
        return pcd_bytes(points, colours=colours)
    if suffix == ".ply":
        return ply_bytes(points, colours)
    raise InputError(f"{path}: expected a .ply or .pcd file name")


def _header(data: bytes, path: Path, end_marker: bytes, limit: int = 65536) -> tuple[str, int]:
    """The header text up to and including the line that starts with ``end_marker``; the
    offset of the data after it."""
    pos = 0
    while pos < min(len(data), limit):
        nl = data.find(b"\n", pos)
        if nl < 0:
            break
        if data[pos:nl].strip().startswith(end_marker):
            try:
                return data[:nl + 1].decode("ascii"), nl + 1
            except UnicodeDecodeError:
                break
        pos = nl + 1
    raise InputError(f"{path}: no readable {end_marker.decode()} header line (not a "
                     f"{path.suffix.lstrip('.').upper()} point cloud?)")


def _xyz(table: np.ndarray, names: list[str], path: Path) -> np.ndarray:
    missing = [c for c in "xyz" if c not in names]
    if missing:
        raise InputError(f"{path}: the points have no {', '.join(missing)} field (found "
                         f"{', '.join(names)})")
    return np.column_stack([table[c].astype(np.float64) for c in "xyz"])


def _read_pcd(path: Path, data: bytes) -> Cloud:
    text, offset = _header(data, path, b"DATA")
    head: dict[str, list[str]] = {}
    for line in text.splitlines():
        parts = line.split()
        if parts and not parts[0].startswith("#"):
            head[parts[0].upper()] = parts[1:]
    try:
        fields, sizes, types = head["FIELDS"], [int(s) for s in head["SIZE"]], head["TYPE"]
        counts = [int(c) for c in head.get("COUNT", ["1"] * len(fields))]
        width, height = int(head["WIDTH"][0]), int(head.get("HEIGHT", ["1"])[0])
        n = int(head.get("POINTS", [str(width * height)])[0])
        mode = head["DATA"][0].lower()
    except (KeyError, ValueError, IndexError) as exc:
        raise InputError(f"{path}: PCD header incomplete or malformed ({exc})") from None
    if not len(fields) == len(sizes) == len(types) == len(counts) or n != width * height \
            or n <= 0:
        raise InputError(f"{path}: PCD header inconsistent (FIELDS/SIZE/TYPE/COUNT lengths, or "
                         f"POINTS {n} != WIDTH {width} x HEIGHT {height})")
    try:
        dtype = np.dtype([(f, _PCD_TYPES[(t.upper(), s)], (c,)) if c > 1 else
                          (f, _PCD_TYPES[(t.upper(), s)])
                          for f, s, t, c in zip(fields, sizes, types, counts, strict=True)])
    except (KeyError, ValueError) as exc:
        raise InputError(f"{path}: unsupported PCD field type or duplicate field ({exc})") from None
    if mode == "binary":
        body = data[offset:]
        if len(body) < n * dtype.itemsize:
            raise InputError(f"{path}: truncated: {n} points need {n * dtype.itemsize} bytes "
                             f"of data, found {len(body)}")
        table = np.frombuffer(body, dtype=dtype.newbyteorder("<"), count=n)
    elif mode == "ascii":
        rows = data[offset:].decode("ascii", errors="replace").split()
        per_point = sum(counts)
        if len(rows) < n * per_point:
            raise InputError(f"{path}: truncated: {n} points of {per_point} values need "
                             f"{n * per_point} values, found {len(rows)}")
        try:
            values = np.asarray(rows[:n * per_point], dtype=np.float64).reshape(n, per_point)
        except ValueError:
            raise InputError(f"{path}: ascii PCD data has values that are not numbers") from None
        table = np.zeros(n, dtype=[(f, "f8") for f, c in zip(fields, counts, strict=True)
                                   if c == 1])
        for f, k, c in zip(fields, np.cumsum([0, *counts[:-1]]), counts, strict=True):
            if c == 1:
                table[f] = values[:, k]
    else:
        raise InputError(f"{path}: PCD DATA {mode} is not read here; save the cloud as binary or "
                         "ascii (e.g. pcl_convert_pcd_ascii_binary IN OUT 1)")
    points = _xyz(table, list(table.dtype.names), path)
    return Cloud(points, (height, width) if height > 1 else None)


def _read_ply(path: Path, data: bytes) -> Cloud:
    text, offset = _header(data, path, b"end_header")
    lines = [ln.split() for ln in text.splitlines()]
    if not lines or lines[0] != ["ply"]:
        raise InputError(f"{path}: not a PLY file (no 'ply' on the first line)")
    fmt = next((ln[1] for ln in lines if ln[:1] == ["format"] and len(ln) > 1), None)
    orders = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
    if fmt not in orders:
        raise InputError(f"{path}: PLY format {fmt!r}: expected ascii, binary_little_endian or "
                         "binary_big_endian")
    elements = [i for i, ln in enumerate(lines) if ln[:1] == ["element"]]
    if not elements or lines[elements[0]][1:2] != ["vertex"]:
        raise InputError(f"{path}: the first PLY element is not 'vertex'")
    try:
        n = int(lines[elements[0]][2])
    except (IndexError, ValueError):
        raise InputError(f"{path}: the vertex element has no count") from None
    stop = elements[1] if len(elements) > 1 else len(lines)
    props = [ln for ln in lines[elements[0] + 1:stop] if ln[:1] == ["property"]]
    if any(len(p) != 3 for p in props):
        raise InputError(f"{path}: list properties on vertices are not read here")
    try:
        dtype = np.dtype([(p[2], _PLY_TYPES[p[1]]) for p in props])
    except (KeyError, ValueError) as exc:
        raise InputError(f"{path}: unsupported PLY vertex property ({exc})") from None
    if n <= 0:
        raise InputError(f"{path}: the cloud has no points")
    if orders[fmt] is None:
        rows = data[offset:].decode("ascii", errors="replace").splitlines()
        try:
            values = np.asarray([r.split()[:len(props)] for r in rows[:n]], dtype=np.float64)
        except ValueError:
            raise InputError(f"{path}: ascii PLY vertices are not rows of "
                             f"{len(props)} numbers") from None
        if values.shape != (n, len(props)):
            raise InputError(f"{path}: truncated: {n} vertices expected, found {len(values)}")
        table = {p[2]: values[:, k] for k, p in enumerate(props)}
        points = _xyz(table, [p[2] for p in props], path)
    else:
        body = data[offset:]
        if len(body) < n * dtype.itemsize:
            raise InputError(f"{path}: truncated: {n} vertices need {n * dtype.itemsize} bytes, "
                             f"found {len(body)}")
        table = np.frombuffer(body, dtype=dtype.newbyteorder(orders[fmt]), count=n)
        points = _xyz(table, list(dtype.names), path)
    return Cloud(points, None)


def read_cloud(path: str | Path) -> Cloud:
    """A PCD or PLY file's points (metres; NaN rows where a coordinate is not finite);
    InputError naming the file for anything that is not such a cloud."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (expected a PCD or PLY point cloud)")
    data = path.read_bytes()
    cloud = _read_pcd(path, data) if path.suffix.lower() == ".pcd" else _read_ply(path, data)
    finite = np.isfinite(cloud.points).all(axis=1)
    return Cloud(np.where(finite[:, None], cloud.points, np.nan), cloud.shape)


def in_front(cloud: Cloud, source: str = "cloud") -> Cloud:
    """The cloud with points at or behind the camera plane (z <= 0) made NaN; InputError when
    none is left (not a camera-frame cloud)."""
    with np.errstate(invalid="ignore"):
        front = cloud.points[:, 2] > 0
    if not front.any():
        raise InputError(f"{source}: no point in front of the camera (z > 0): expected a cloud "
                         "in the camera frame (OpenCV optical: x right, y down, z forward)")
    return Cloud(np.where(front[:, None], cloud.points, np.nan), cloud.shape)


def fit_intrinsics(cloud: Cloud, source: str = "cloud") -> Intrinsics:
    """Pinhole intrinsics of an organised cloud's pixel grid, by least squares of
    u = fx x/z + cx and v = fy y/z + cy; InputError where they do not reproduce it within
    :data:`MAX_FIT_RESIDUAL_PX` (not a pinhole grid)."""
    if cloud.shape is None:
        raise InputError(f"{source}: an unorganised cloud has no pixel grid: give its intrinsics")
    h, w = cloud.shape
    pts = cloud.points.reshape(h, w, 3)
    v, u = np.nonzero(np.isfinite(pts[..., 2]))
    if len(u) < 10 or np.ptp(u) < 2 or np.ptp(v) < 2:
        raise InputError(f"{source}: too few points to fit intrinsics to: give them")
    p = pts[v, u]
    out = []
    for coord, pix in ((p[:, 0] / p[:, 2], u), (p[:, 1] / p[:, 2], v)):
        a = np.column_stack((coord, np.ones_like(coord)))
        (f, c), *_ = np.linalg.lstsq(a, pix.astype(np.float64), rcond=None)
        residual = float(np.sqrt(np.mean((a @ (f, c) - pix) ** 2)))
        if not (f > 0 and residual <= MAX_FIT_RESIDUAL_PX):
            raise InputError(f"{source}: its points do not lie on a pinhole grid (fitted focal "
                             f"{f:.1f} px, residual {residual:.2f} px): give --intrinsics")
        out += [float(f), float(c)]
    fx, cx, fy, cy = out
    return Intrinsics(fx, fy, cx, cy, w, h)


def depth_from_cloud(cloud: Cloud, intr: Intrinsics | None, source: str = "cloud"
                     ) -> tuple[np.ndarray, Intrinsics]:
    """(z-depth image in metres, float32, 0 = none; its intrinsics) of a camera-frame cloud.

    Organised: the grid is the image (the given intrinsics must be of its size; none given, they
    are fitted). Unorganised: projected through ``intr``, nearest point per pixel."""
    cloud = in_front(cloud, source)
    if cloud.organised:
        h, w = cloud.shape
        if intr is None:
            intr = fit_intrinsics(cloud, source)
        elif (intr.width, intr.height) != (w, h):
            raise InputError(f"{source}: an organised {w}x{h} cloud, but the intrinsics are for "
                             f"{intr.width}x{intr.height}")
        z = cloud.points[:, 2].reshape(h, w)
        return np.where(np.isfinite(z), z, 0.0).astype(np.float32), intr
    if intr is None:
        raise InputError(f"{source}: an unorganised cloud needs intrinsics to be projected")
    from stairloc.inference.geometry.camera import project

    pts = cloud.points[np.isfinite(cloud.points[:, 2])]
    uv = np.rint(project(pts, intr))
    inside = (np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] < intr.width)
              & (uv[:, 1] >= 0) & (uv[:, 1] < intr.height))
    if not inside.any():
        raise InputError(f"{source}: no point projects into the {intr.width}x{intr.height} "
                         "image (is the cloud in this camera's frame?)")
    depth = np.full(intr.width * intr.height, np.inf)
    index = uv[inside, 1].astype(np.int64) * intr.width + uv[inside, 0].astype(np.int64)
    np.minimum.at(depth, index, pts[inside, 2])
    depth = depth.reshape(intr.height, intr.width)
    return np.where(np.isfinite(depth), depth, 0.0).astype(np.float32), intr
