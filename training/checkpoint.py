"""Detector checkpoints: the project's own and official YOLOv5 v6/v7 P5 ``.pt`` files.

Both are read by one restricted unpickler that runs nothing from the file: it rebuilds tensors
and plain containers, maps the original repository's module classes (``models.*``, ``utils.*``,
``torch.nn.modules.*``) to inert placeholders that only hold their state, and refuses every other
global (``os.system``, ``builtins.eval``, ...). An official model is then rebuilt from the
checkpoint's own architecture dict and its weights loaded with ``strict=True``.

The project's checkpoints are plain dicts (``format: stairloc-yolov5``) of tensors, numbers and
strings, written atomically.
"""

from __future__ import annotations

import collections
import io
import pickle
import types
import zipfile
from pathlib import Path
from typing import Any

import torch

from stairloc.inference.common.atomic import write_bytes_atomic
from stairloc.inference.common.errors import ConfigError, InputError, ModelFormatError
from stairloc.training.yolo_model import YoloV5, check_arch

FORMAT = "stairloc-yolov5"
_PLACEHOLDER_MODULES = ("models.", "utils.", "torch.nn.modules.")
_OFFICIAL_MODEL_CLASSES = {"models.yolo.Model", "models.yolo.DetectionModel"}


class _Inert:
    """Stands in for a class named by the pickle; keeps the state it is given, does nothing."""

    _qualname = "?"

    def __new__(cls, *args: Any, **kwargs: Any) -> _Inert:
        obj = object.__new__(cls)
        obj.__dict__["_args"] = args
        return obj

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:
            state = {**(state[0] or {}), **(state[1] or {})}
        self.__dict__["_state"] = state if isinstance(state, dict) else {"_value": state}

    @property
    def state(self) -> dict:
        return self.__dict__.get("_state", {})


_placeholders: dict[str, type] = {}


def _placeholder(module: str, name: str) -> type:
    key = f"{module}.{name}"
    if key not in _placeholders:
        _placeholders[key] = type(name, (_Inert,), {"_qualname": key})
    return _placeholders[key]


def _allowed_global(module: str, name: str) -> Any:
    if (module, name) == ("collections", "OrderedDict"):
        return collections.OrderedDict
    if module in ("builtins", "__builtin__") and name in ("set", "frozenset"):
        return {"set": set, "frozenset": frozenset}[name]
    if module == "torch._utils" and name in ("_rebuild_tensor_v2", "_rebuild_parameter",
                                             "_rebuild_parameter_with_state"):
        return getattr(torch._utils, name)
    if module == "torch" and name == "Size":
        return torch.Size
    if module == "torch" and isinstance(getattr(torch, name, None), torch.dtype):
        return getattr(torch, name)
    if module.startswith(_PLACEHOLDER_MODULES):
        return _placeholder(module, name)
    return None


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        found = _allowed_global(module, name)
        if found is None:
            raise pickle.UnpicklingError(
                f"refusing to load '{module}.{name}': only tensors, plain containers and model "
                "classes (as inert placeholders) may appear in a checkpoint")
        return found


#: What torch.load needs of a pickle module, with the restricted Unpickler.
_restricted_pickle = types.SimpleNamespace(Unpickler=_RestrictedUnpickler, load=None,
                                           __name__="stairloc_restricted_pickle")


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint's top-level dict, read without running anything from the file."""
    path = Path(path)
    if not path.is_file():
        hint = ""
        if path.name.startswith("yolov5") and path.suffix == ".pt":
            hint = (" (the official YOLOv5 weights are released at "
                    "https://github.com/ultralytics/yolov5/releases, AGPL-3.0; --weights '' "
                    "trains from scratch)")
        raise InputError(f"{path}: no such checkpoint{hint}")
    head = path.open("rb").read(4)
    if not head:
        raise ModelFormatError(f"{path}: an empty file (expected a torch checkpoint)")
    # torch.save writes a zip archive (PK..) since torch 1.6; before, a bare pickle stream.
    if head[:1] == b"\x80":
        raise ModelFormatError(f"{path}: a legacy (before torch 1.6) checkpoint or a plain "
                               "pickle: stairloc reads only torch.save's zip format (without "
                               "running code from the file); load and re-save it with a current "
                               "torch")
    if head[:2] != b"PK":
        raise ModelFormatError(f"{path}: not a torch checkpoint (torch.save writes a zip "
                               f"archive; this file starts with bytes {head.hex()})")
    try:
        obj = torch.load(path, map_location="cpu", pickle_module=_restricted_pickle,
                         weights_only=False)
    except pickle.UnpicklingError as exc:
        raise ModelFormatError(f"{path}: {exc}") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, ValueError, KeyError, OSError,
            TypeError, AttributeError) as exc:
        raise ModelFormatError(f"{path}: not a readable torch checkpoint (corrupt or truncated?): "
                               f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                               ) from None
    if not isinstance(obj, dict):
        raise ModelFormatError(f"{path}: expected a checkpoint dict, found {type(obj).__name__}")
    return obj


def _module_state_dict(module: _Inert, prefix: str = "") -> dict[str, torch.Tensor]:
    state = module.state
    out: dict[str, torch.Tensor] = {}
    skip = set(state.get("_non_persistent_buffers_set", ()))
    for key in ("_parameters", "_buffers"):
        for name, t in (state.get(key) or {}).items():
            if t is not None and name not in skip:
                out[prefix + name] = t.detach().float() if t.is_floating_point() else t.detach()
    for name, child in (state.get("_modules") or {}).items():
        if isinstance(child, _Inert):
            out.update(_module_state_dict(child, f"{prefix}{name}."))
    return out


def _names_list(names: Any, nc: int) -> list[str]:
    if isinstance(names, dict):
        names = [names[k] for k in sorted(names)]
    if not isinstance(names, (list, tuple)) or len(names) != nc:
        return [f"class{i}" for i in range(nc)]
    return [str(n) for n in names]


def model_from_official(ckpt: dict, source: str) -> YoloV5:
    """Rebuild an official YOLOv5 P5 model from its own ``yaml`` and load it strictly."""
    obj = ckpt.get("ema") or ckpt.get("model")
    kind = getattr(obj, "_qualname", type(obj).__name__)
    if kind not in _OFFICIAL_MODEL_CLASSES:
        raise ModelFormatError(f"{source}: holds a {kind}, not a YOLOv5 detection model "
                               f"({' or '.join(sorted(_OFFICIAL_MODEL_CLASSES))})")
    arch = obj.state.get("yaml")
    if not isinstance(arch, dict):
        raise ModelFormatError(f"{source}: the model has no architecture dict ('yaml')")
    try:
        check_arch(arch, source)
    except ConfigError as exc:
        raise ModelFormatError(f"{exc} (supported: YOLOv5 v6/v7 P5 architectures)") from None
    names = _names_list(obj.state.get("names"), arch["nc"])
    model = YoloV5(arch, names)
    _load_strict(model, _module_state_dict(obj), source)
    return model


def _load_strict(model: YoloV5, state: dict[str, torch.Tensor], source: str) -> None:
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = [k for k in own if k in state and own[k].shape != state[k].shape]
    if missing or unexpected or wrong:
        parts = []
        for label, keys in (("missing", missing), ("unexpected", unexpected),
                            ("wrong shape", wrong)):
            if keys:
                more = ", ..." if len(keys) > 3 else ""
                parts.append(f"{label} {len(keys)} ({', '.join(keys[:3])}{more})")
        raise ModelFormatError(f"{source}: weights do not fit the architecture: {'; '.join(parts)}")
    model.load_state_dict(state, strict=True)


def load_detector(path: str | Path) -> tuple[YoloV5, dict]:
    """A detector from a project or official checkpoint, in eval mode, with the checkpoint dict
    (``info``: image size, data, provenance, where known)."""
    source = str(path)
    ckpt = read_checkpoint(path)
    if ckpt.get("format") == FORMAT:
        try:
            arch = check_arch(ckpt["arch"], source)
            model = YoloV5(arch, ckpt["names"])
            weights = ckpt.get("ema") or ckpt["model"]
        except (KeyError, TypeError, ConfigError) as exc:
            raise ModelFormatError(f"{source}: incomplete stairloc checkpoint ({exc})") from None
        _load_strict(model, weights, source)
        info = dict(ckpt.get("info") or {})
    else:
        model = model_from_official(ckpt, source)
        info = {"img": 640, "pretrained": Path(source).name,
                "license": "AGPL-3.0 (official YOLOv5 weights)"}
    return model.eval(), info


def save_checkpoint(path: str | Path, payload: dict) -> None:
    """Write a project checkpoint atomically (never a half-written ``last.pt``)."""
    buf = io.BytesIO()
    torch.save({"format": FORMAT, **payload}, buf)
    write_bytes_atomic(path, buf.getvalue())


def transfer_weights(model: YoloV5, source: YoloV5, head_rows: bool = True) -> tuple[int, int]:
    """Copy every weight of ``source`` into ``model`` (same architecture but possibly another
    ``nc``): all layers as they are, the head's box and objectness rows; only the class outputs
    keep their fresh initialisation. With ``head_rows`` false a head of another ``nc`` is not
    copied at all (YOLOv5's fine-tuning). Returns (tensors copied whole, head tensors copied in
    part)."""
    dst, src = model.state_dict(), source.state_dict()
    whole = partial = 0
    na = model.detect.na
    no_dst, no_src = model.detect.no, source.detect.no
    for key, value in dst.items():
        if key not in src:
            continue
        if src[key].shape == value.shape and not (key.startswith(f"model.{len(model.model) - 1}.m.")
                                                  and no_dst != no_src):
            value.copy_(src[key])
            whole += 1
        elif key.startswith(f"model.{len(model.model) - 1}.m."):
            if not head_rows:
                continue
            d = value.view(na, no_dst, *value.shape[1:])
            s = src[key].view(na, no_src, *src[key].shape[1:])
            if d.shape[2:] != s.shape[2:]:
                raise ModelFormatError(f"head {key}: input widths differ ({tuple(s.shape)} vs "
                                       f"{tuple(d.shape)}): pretrained weights of another size")
            d[:, :5].copy_(s[:, :5])
            partial += 1
        else:
            raise ModelFormatError(f"{key}: shape {tuple(src[key].shape)} in the pretrained "
                                   f"weights, {tuple(value.shape)} in the model: another size "
                                   "(use the --cfg the weights were trained with)")
    model.load_state_dict(dst)
    return whole, partial
