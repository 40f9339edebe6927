"""ROS params YAML -> NodeConfig: xr1_msgs_py.params when it is there, else this reader.

Same contract (ARCHITECTURE.md): unknown key, wrong type or missing file raise an error
naming the file, the key and the type.
"""

from __future__ import annotations

import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


def load_params(path: str | Path, node_name: str, cls: type[T]) -> T:
    try:
        from xr1_msgs_py.params import load_params as shared
    except ImportError:
        return _load(Path(path), node_name, cls)
    return shared(path, node_name, cls)


def _load(path: Path, node_name: str, cls: type[T]) -> T:
    import yaml

    if not path.is_file():
        raise FileNotFoundError(f"params file not found: {path}")
    doc = yaml.safe_load(path.read_text()) or {}
    section = doc.get(node_name, doc.get("/**"))
    if not isinstance(section, dict) or "ros__parameters" not in section:
        raise ValueError(f"{path}: no '{node_name}: ros__parameters:' section")
    hints = typing.get_type_hints(cls)
    values: dict[str, Any] = {}
    for key, value in (section["ros__parameters"] or {}).items():
        if key not in hints:
            raise ValueError(f"{path}: unknown parameter '{key}' for {node_name}")
        want = hints[key]
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise TypeError(f"{path}: parameter '{key}' must be {want.__name__}, got "
                            f"{type(value).__name__}")
        values[key] = value
    return cls(**values)  # type: ignore[call-arg]


__all__ = ["load_params"]
