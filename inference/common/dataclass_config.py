"""One way from a YAML mapping to a frozen dataclass config, with the limits on the fields.

Used by the pipeline config (:mod:`stairloc.inference.config`), the training config
(:mod:`stairloc.training.train_config`) and the synthetic scenes'
(:mod:`stairloc.data.synth.scene`). A field's value is converted to its default's type: bool,
int, float, str; a tuple like the default's (names, any count; numbers, where one number stands
for a range [v, v]); a mapping with its default's keys; a nested config. A field left out keeps
its default; an unknown field, a wrong type or a value outside the field's limits is a
:class:`~stairloc.inference.common.errors.ConfigError` naming ``section.field``.

Limits live on the fields: ``field(default=..., metadata=limits(...))``; a class's
``_limits`` is the rule for its numeric fields that declare none. Checks across fields stay
with each config (``PipelineConfig.validate``, the scenes' ``_validate``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from stairloc.inference.common.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Limits:
    """Allowed values of a numeric or string field: ``lo`` and ``hi`` (``lo_open``: lo itself
    excluded), or ``choices`` for a string."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] | None = None

    def check(self, value: Any, name: str) -> None:
        if self.choices is not None:
            if value not in self.choices:
                raise ConfigError(f"{name}: expected one of {', '.join(self.choices)}, "
                                  f"got {value!r}")
            return
        if isinstance(value, str) or not isinstance(value, (int, float)):
            return
        low_ok = self.lo is None or (value > self.lo if self.lo_open else value >= self.lo)
        if not math.isfinite(value) or not low_ok or (self.hi is not None and value > self.hi):
            raise ConfigError(f"{name}: expected {self.describe()}, got {value}")

    def describe(self) -> str:
        if (self.lo, self.hi, self.lo_open) == (0, 1, False):
            return "a fraction in [0, 1]"
        if (self.lo, self.hi, self.lo_open) == (0, 1, True):
            return "a fraction in (0, 1]"
        if self.hi is None and self.lo == 0:
            return "a positive number" if self.lo_open else "a non-negative number"
        lo = "" if self.lo is None else f"{'>' if self.lo_open else '>='} {self.lo:g}"
        hi = "" if self.hi is None else f"<= {self.hi:g}"
        return "a finite number " + " and ".join(p for p in (lo, hi) if p)


POSITIVE = Limits(lo=0, lo_open=True)
NON_NEGATIVE = Limits(lo=0)
FRACTION = Limits(lo=0, hi=1)
OPEN_FRACTION = Limits(lo=0, hi=1, lo_open=True)
ANY = Limits()


def up_to(hi: float) -> Limits:
    """Positive and at most ``hi``."""
    return Limits(lo=0, hi=hi, lo_open=True)


def limits(rule: Limits) -> dict[str, Limits]:
    """Field metadata declaring ``rule``: ``field(default=x, metadata=limits(FRACTION))``."""
    return {"limits": rule}


def choices(*names: str) -> dict[str, Limits]:
    """Field metadata of a string field that takes one of ``names``."""
    return limits(Limits(choices=tuple(names)))


def build_config(cls: type, data: Any, where: str = "",
                 moved: Mapping[str, str] | None = None, base: Any = None) -> Any:
    """``cls`` from a parsed YAML mapping (None: the defaults). ``where``: the section's
    dotted name for errors; ``moved``: old dotted names -> the ones that replaced them;
    ``base``: a ``cls`` whose values the fields the mapping leaves out keep (default: the
    code's defaults)."""
    defaults = cls() if base is None else base
    if data is None:
        return defaults
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or 'config'}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    rule = getattr(cls, "_limits", ANY)
    kwargs = {}
    for key, value in data.items():
        name = f"{where}.{key}" if where else str(key)
        if moved and name in moved:
            raise ConfigError(f"{name}: now {moved[name]}")
        if key not in fields:
            raise ConfigError(f"{name}: unknown field (expected one of {', '.join(fields)})")
        default = getattr(defaults, key)
        if dataclasses.is_dataclass(default):
            kwargs[key] = build_config(type(default), value, name, moved, default)
            continue
        if isinstance(default, dict):
            kwargs[key] = _mapping(default, value, name, fields[key].metadata.get("extra_keys",
                                                                                  ()))
            continue
        converted = _convert(default, value, name)
        field_rule = fields[key].metadata.get("limits", rule)
        if not isinstance(converted, bool):      # a switch has no numeric limits (false is 0)
            for item in converted if isinstance(converted, tuple) else (converted,):
                field_rule.check(item, name)
        kwargs[key] = converted
    return dataclasses.replace(defaults, **kwargs)


def plain_mapping(obj: Any) -> Any:
    """A config (nested dataclasses, tuples, mappings) as plain YAML / JSON values: dicts and
    lists; what :func:`build_config` reads back to an equal config."""
    if dataclasses.is_dataclass(obj):
        return {f.name: plain_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {k: plain_mapping(v) for k, v in obj.items()}
    if isinstance(obj, (tuple, list)):
        return [plain_mapping(v) for v in obj]
    return obj


def check_defaults(obj: Any, where: str = "") -> None:
    """Every field of ``obj`` (a built config, nested ones too) within its limits: for values
    set in code, e.g. by :func:`dataclasses.replace`."""
    rule = getattr(type(obj), "_limits", ANY)
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{where}.{f.name}" if where else f.name
        if dataclasses.is_dataclass(value):
            check_defaults(value, name)
        elif not isinstance(value, bool):
            for item in value if isinstance(value, tuple) else (value,):
                f.metadata.get("limits", rule).check(item, name)


def _convert(default: Any, value: Any, name: str) -> Any:
    """``value`` as the type of ``default``; ConfigError naming ``name`` where it is not."""
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or float(value) != int(value):
                raise TypeError
            return int(value)
        if isinstance(default, float):
            if isinstance(value, bool) or isinstance(value, str):
                raise TypeError
            return float(value)
        if isinstance(default, tuple) and default and isinstance(default[0], str):
            # Names (any count, one alone given as itself).
            items = [value] if isinstance(value, str) else list(value)
            if not items or not all(isinstance(v, str) for v in items):
                raise TypeError
            return tuple(items)
        if isinstance(default, tuple):
            if len(default) == 2 and isinstance(value, (int, float)):
                value = (value, value)          # a range given as one value
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise TypeError
            items = list(value)
            if len(items) != len(default):
                raise TypeError
            return tuple(_convert(d, v, name) for d, v in zip(default, items, strict=True))
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError
            return value
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name}: expected {_kind(default)} like {default!r}, "
                          f"got {value!r}") from None
    return value


def _mapping(default: dict, value: Any, name: str, extra_keys: tuple[str, ...]) -> dict:
    """A mapping field: the keys its default has (and ``extra_keys``), the rest defaulted."""
    if not isinstance(value, Mapping):
        raise ConfigError(f"{name}: expected a mapping")
    allowed = [*default, *extra_keys]
    unknown = [k for k in value if k not in allowed]
    if unknown:
        raise ConfigError(f"{name}.{unknown[0]}: unknown field (expected {', '.join(allowed)})")
    return {**default, **value}


def _kind(default: Any) -> str:
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, (int, float)):
        return "an integer" if isinstance(default, int) else "a number"
    if isinstance(default, tuple):
        return f"a list of {len(default)}"
    return type(default).__name__
