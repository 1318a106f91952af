"""Reading a YAML mapping from a file, with one-line errors that name the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from stairloc.inference.common.errors import StairlocError


def read_yaml_mapping(path: str | Path, what: str,
                      error: type[StairlocError] = StairlocError) -> dict[str, Any]:
    """The mapping in a YAML file (an empty file is an empty mapping); ``what`` names the
    expected content in the errors, raised as ``error``."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such file (expected {what} YAML)")
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise error(f"{path}: expected a mapping of {what} fields")
    return data
