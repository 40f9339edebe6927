"""ros_ws/src/xr1_msgs/msg/*.msg and the generated Python classes agree field by field."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

MSG_DIR = Path(__file__).resolve().parents[2] / "ros_ws" / "src" / "xr1_msgs" / "msg"
# rosbags' names of primitive types -> rosidl's Python field type names.
_PRIMITIVE = {"float64": "double", "float32": "float", "bool": "boolean", "byte": "octet",
              "char": "uint8"}


def _rosidl_name(node) -> str:
    kind, detail = node
    if kind == Nodetype.BASE:
        name, bound = detail
        name = _PRIMITIVE.get(name, name)
        return f"{name}<={bound}" if bound else name
    if kind == Nodetype.NAME:
        pkg, _, typ = detail.split("/")
        return f"{pkg}/{typ}"
    if kind == Nodetype.ARRAY:
        inner, size = detail
        return f"{_rosidl_name(inner)}[{size}]"
    inner, bound = detail  # SEQUENCE
    return f"sequence<{_rosidl_name(inner)}, {bound}>" if bound else f"sequence<{_rosidl_name(inner)}>"


@pytest.mark.parametrize("path", sorted(MSG_DIR.glob("*.msg")), ids=lambda p: p.stem)
def test_generated_class_matches_msg_file(path):
    full = f"xr1_msgs/msg/{path.stem}"
    consts, fields = get_types_from_msg(path.read_text(), full)[full]
    cls = getattr(importlib.import_module("xr1_msgs.msg"), path.stem)
    generated = cls.get_fields_and_field_types()
    assert list(generated) == [name for name, _ in fields]  # same fields, same order
    for name, node in fields:
        assert generated[name] == _rosidl_name(node), name
    for name, _, value in consts:
        assert getattr(cls, name) == value, name
    assert {c[0] for c in consts} == set(type(cls).__dict__[f"_Metaclass_{path.stem}__constants"])


def test_both_messages_exist():
    assert {p.stem for p in MSG_DIR.glob("*.msg")} >= {"ActionChunk", "PolicyStatus"}
