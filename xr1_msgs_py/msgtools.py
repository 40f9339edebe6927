"""Message types by name, filling messages from YAML-style dicts, messages as YAML.

A small stand-in for rosidl_runtime_py (not installable from PyPI): `get_message_class`,
`set_message_fields` and `message_to_dict` / `message_to_yaml`, driven by the generated
classes' SLOT_TYPES, so they work for any installed message type. No ROS graph involved.
"""

from __future__ import annotations

import array
import importlib
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import yaml
from rosidl_parser import definition as idl


class MessageTypeError(ValueError):
    """A message type name that is malformed or not installed."""


class FieldError(ValueError):
    """A value that cannot go into a message field; `path` is the dotted field name."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        super().__init__(f"field '{path}': {problem}" if path else problem)


def get_message_class(type_name: str) -> type:
    """The generated class of `pkg/msg/Type` (or `pkg/Type`), e.g. std_msgs/msg/String."""
    parts = type_name.strip("/").split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise MessageTypeError(f"invalid message type {type_name!r}: expected 'pkg/msg/Type' or 'pkg/Type'")
    pkg, _, name = parts
    try:
        module = importlib.import_module(f"{pkg}.msg")
    except ModuleNotFoundError:
        raise MessageTypeError(
            f"unknown message type {type_name!r}: no installed message package {pkg!r}") from None
    cls = getattr(module, name, None)
    if not (isinstance(cls, type) and hasattr(cls, "get_fields_and_field_types")):
        known = sorted(n for n in dir(module) if not n.startswith("_") and n[0].isupper())
        raise MessageTypeError(f"unknown message type {type_name!r}: {pkg} has {known}")
    return cls


def type_name_of(cls_or_msg: Any) -> str:
    """'pkg/msg/Type' of a message class or instance."""
    cls = cls_or_msg if isinstance(cls_or_msg, type) else type(cls_or_msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _class_of(nt: idl.NamespacedType) -> type:
    return get_message_class("/".join([*nt.namespaces, nt.name]))


def _now_stamp(cls: type) -> Any:
    ns = time.time_ns()
    return cls(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _convert(slot: idl.AbstractType, value: Any, path: str) -> Any:
    if isinstance(slot, idl.NamespacedType):
        cls = _class_of(slot)
        if isinstance(value, cls):
            return value
        full = "/".join([*slot.namespaces, slot.name])
        if full == "builtin_interfaces/msg/Time" and value == "now":
            return _now_stamp(cls)
        if full == "std_msgs/msg/Header" and value == "auto":
            header = cls()
            header.stamp = _now_stamp(type(header.stamp))
            return header
        if not isinstance(value, Mapping):
            raise FieldError(path, f"expected a mapping for {full}, got {value!r}")
        msg = cls(check_fields=True)
        set_message_fields(msg, value, _prefix=path + ".")
        return msg
    if isinstance(slot, idl.AbstractNestedType):
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
            raise FieldError(path, f"expected a list, got {value!r}")
        items = [_convert(slot.value_type, v, f"{path}[{i}]") for i, v in enumerate(value)]
        if isinstance(slot, idl.Array) and len(items) != slot.size:
            raise FieldError(path, f"expected exactly {slot.size} values, got {len(items)}")
        return items
    if isinstance(slot, idl.AbstractGenericString):
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise FieldError(path, f"expected a string, got {value!r}")
        return str(value)  # as ros2cli: a number given for a string field is its text
    if isinstance(slot, idl.BasicType):
        kind = slot.typename
        if kind in idl.FLOATING_POINT_TYPES:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise FieldError(path, f"expected a number ({kind}), got {value!r}")
            return float(value)
        if kind in idl.INTEGER_TYPES:
            if isinstance(value, bool) or not isinstance(value, int):
                raise FieldError(path, f"expected an integer ({kind}), got {value!r}")
            return value
        if kind == "boolean":
            if not isinstance(value, bool):
                raise FieldError(path, f"expected true or false, got {value!r}")
            return value
        if kind == "octet":
            if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 256:
                return bytes([value])
            if isinstance(value, bytes) and len(value) == 1:
                return value
            raise FieldError(path, f"expected a byte (0..255), got {value!r}")
        if kind in ("char", "wchar"):
            if isinstance(value, str) and len(value) == 1:
                return value
            raise FieldError(path, f"expected one character, got {value!r}")
    raise FieldError(path, f"unsupported field type {type(slot).__name__}")


def set_message_fields(msg: Any, values: Mapping[str, Any], _prefix: str = "") -> Any:
    """Fill `msg` from a dict like ros2cli's YAML values ({header: {frame_id: a}, ...}).

    Nested messages come from nested dicts, sequences from lists; ints are accepted for
    floats; `now` fills a builtin_interfaces/Time and `auto` a std_msgs/Header with the
    current time. Raises FieldError naming the dotted field for an unknown field, a wrong
    type or an out-of-range value (the generated setters check ranges when the message was
    made with check_fields=True, as the CLI does).
    """
    if not isinstance(values, Mapping):
        raise FieldError(_prefix.rstrip("."), f"expected a mapping of field names, got {values!r}")
    fields = list(msg.get_fields_and_field_types())
    for name, value in values.items():
        path = f"{_prefix}{name}"
        if name not in fields:
            raise FieldError(path, f"{type_name_of(msg)} has no such field; fields are {fields}")
        slot = msg.SLOT_TYPES[fields.index(name)]
        converted = _convert(slot, value, path)
        try:
            setattr(msg, name, converted)
        except (AssertionError, TypeError, ValueError, OverflowError) as e:
            raise FieldError(path, str(e) or f"invalid value {value!r}") from None
    return msg


def _plain(value: Any, truncate: int | None, no_arr: bool, no_str: bool) -> Any:
    if hasattr(value, "get_fields_and_field_types"):
        return message_to_dict(value, truncate, no_arr, no_str)
    if isinstance(value, (array.array, np.ndarray)):
        value = value.tolist()
    if isinstance(value, bytes):
        value = list(value)
    if isinstance(value, (list, tuple)):
        if no_arr:
            return f"<sequence length: {len(value)}>"
        cut = truncate is not None and len(value) > truncate
        items = [_plain(v, truncate, no_arr, no_str) for v in (value[:truncate] if cut else value)]
        return items + ["..."] if cut else items
    if isinstance(value, str):
        if no_str:
            return f"<string length: {len(value)}>"
        if truncate is not None and len(value) > truncate:
            return value[:truncate] + "..."
    if isinstance(value, np.generic):
        return value.item()
    return value


def message_to_dict(
    msg: Any, truncate_length: int | None = 128, no_arr: bool = False, no_str: bool = False
) -> dict[str, Any]:
    """Plain dict of a message, fields in .msg order; long arrays/strings end with '...'."""
    return {
        name: _plain(getattr(msg, name), truncate_length, no_arr, no_str)
        for name in msg.get_fields_and_field_types()
    }


def message_to_yaml(
    msg: Any,
    truncate_length: int | None = 128,
    no_arr: bool = False,
    no_str: bool = False,
    flow_style: bool = False,
) -> str:
    """YAML of a message as `ros2 topic echo` prints it (without the '---' separator)."""
    return yaml.safe_dump(
        message_to_dict(msg, truncate_length, no_arr, no_str),
        width=sys.maxsize, sort_keys=False, default_flow_style=flow_style, allow_unicode=True)


def get_field(msg: Any, dotted: str) -> Any:
    """Value of a dotted field path such as 'header.stamp'; FieldError if it does not exist."""
    value = msg
    for i, part in enumerate(dotted.split(".")):
        if not hasattr(value, "get_fields_and_field_types") or part not in value.get_fields_and_field_types():
            where = ".".join(dotted.split(".")[:i]) or type_name_of(msg)
            raise FieldError(dotted, f"'{part}' is not a field of {where}")
        value = getattr(value, part)
    return value
