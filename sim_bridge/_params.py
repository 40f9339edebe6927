"""Fallback ROS params-YAML reader, used only while `xr1_msgs_py.params` is unavailable.

Same contract: `load_params(path, node_name, cls)` -> frozen dataclass; unknown key, wrong type
or missing file raise an error naming the file, the key and the type.
"""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


def load_params(path: str | Path, node_name: str, cls: type[T]) -> T:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"params file not found: {path}")
    doc = yaml.safe_load(path.read_text()) or {}
    section = doc.get(node_name, doc.get("/**", {}))
    if not isinstance(section, dict) or "ros__parameters" not in section:
        raise ValueError(f"{path}: no '{node_name}: ros__parameters:' section")
    params = section["ros__parameters"] or {}
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for key, value in params.items():
        if key not in fields:
            raise ValueError(f"{path}: unknown parameter '{key}' for {node_name}")
        expected = hints[key]
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
            raise TypeError(
                f"{path}: parameter '{key}' must be {expected.__name__}, got {type(value).__name__}"
            )
        values[key] = value
    return cls(**values)
