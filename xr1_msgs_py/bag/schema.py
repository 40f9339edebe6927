"""Message definitions for MCAP schemas, the way `ros2 bag record` embeds them.

A schema is the `.msg` text of the recorded type followed by the text of every type it uses
(depth-first, each once), separated by a line of 80 '=' and `MSG: pkg/Type`: the `ros2msg`
encoding that rosbag2, Foxglove and rosbags read. The text comes from the installed
`share/<pkg>/msg/<Type>.msg` files of the ROS prefixes (AMENT_PREFIX_PATH, the running Python's
prefix), then from the source packages in `ros_ws/src` (xr1_msgs before it is built).
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
SEPARATOR = "=" * 80

# Field types that are not messages (rosidl builtins), with their bounded-string forms.
_BUILTINS = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
}
_CONSTANT_RE = re.compile(r"^\S+\s+\w+\s*=")
_TYPE_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_/]*)(<=\d+)?(\[[^\]]*\])?$")


class SchemaError(LookupError):
    """A message type whose definition cannot be found or parsed."""


@dataclass(frozen=True)
class MessageSchema:
    name: str  # pkg/msg/Type
    text: str  # ros2msg: the type's .msg text plus its dependencies
    type_hash: str  # RIHS01_... from the installed type description, "" when unknown


def search_roots() -> list[Path]:
    """Prefixes whose `share/` holds installed message packages, then source trees."""
    roots: list[Path] = []
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry:
            roots.append(Path(entry) / "share")
    roots.append(Path(sys.prefix) / "share")
    roots.append(REPO_ROOT / "ros_ws" / "src")
    return roots


def normalise_type(name: str, package: str | None = None) -> str:
    """`pkg/Type`, `pkg/msg/Type` or (inside `package`) `Type` -> `pkg/msg/Type`."""
    parts = name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return name
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 1 and package:
        return f"{package}/msg/{name}"
    raise SchemaError(f"cannot interpret message type name {name!r}")


def _find_file(msg_type: str, suffix: str) -> Path | None:
    pkg, _, typ = msg_type.split("/")
    for root in search_roots():
        candidate = root / pkg / "msg" / f"{typ}{suffix}"
        if candidate.is_file():
            return candidate
    return None


@cache
def message_text(msg_type: str) -> str:
    path = _find_file(msg_type, ".msg")
    if path is None:
        raise SchemaError(
            f"no .msg definition of {msg_type} under {[str(r) for r in search_roots()]}"
        )
    return path.read_text()


@dataclass(frozen=True)
class Field:
    name: str
    base: str  # builtin name, or pkg/msg/Type
    array: str  # "" (scalar), "fixed" ([N]) or "sequence" ([] and [<=N])
    size: int = 0  # N of a fixed array


def parse_fields(msg_type: str, text: str) -> list[Field]:
    """Fields of a .msg text, in order (constants skipped; defaults ignored)."""
    package = msg_type.split("/")[0]
    fields: list[Field] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or _CONSTANT_RE.match(line):  # "uint8 MODE_IDLE = 0" is a constant
            continue
        parts = line.split()
        if len(parts) < 2:
            raise SchemaError(f"{msg_type}: cannot parse line {raw!r}")
        match = _TYPE_RE.match(parts[0])
        if not match:
            raise SchemaError(f"{msg_type}: cannot parse field type {parts[0]!r}")
        base, bracket = match.group(1), match.group(3) or ""
        if base not in _BUILTINS:
            base = "builtin_interfaces/msg/Time" if base == "time" else normalise_type(base, package)
        if not bracket:
            fields.append(Field(parts[1], base, ""))
        elif bracket == "[]" or bracket.startswith("[<="):
            fields.append(Field(parts[1], base, "sequence"))
        else:
            fields.append(Field(parts[1], base, "fixed", int(bracket[1:-1])))
    return fields


def dependencies(msg_type: str, text: str) -> list[str]:
    """Message types used by the fields of `text`, in field order, each once."""
    deps: list[str] = []
    for f in parse_fields(msg_type, text):
        if f.base not in _BUILTINS and f.base not in deps:
            deps.append(f.base)
    return deps


def _type_hash(msg_type: str) -> str:
    path = _find_file(msg_type, ".json")
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text())["type_hashes"]
    except (ValueError, KeyError):
        return ""
    for entry in hashes:
        if entry.get("type_name") == msg_type:
            return str(entry.get("hash_string", ""))
    return ""


@cache
def message_schema(msg_type: str) -> MessageSchema:
    """The ros2msg schema of `msg_type` (any of the spellings `normalise_type` accepts)."""
    msg_type = normalise_type(msg_type)
    top = message_text(msg_type)
    seen = [msg_type]
    order: list[str] = []

    def visit(name: str, text: str) -> None:
        for dep in dependencies(name, text):
            if dep in seen:
                continue
            seen.append(dep)
            order.append(dep)
            visit(dep, message_text(dep))

    visit(msg_type, top)
    parts = [top.rstrip("\n") + "\n"]
    for dep in order:
        short = dep.replace("/msg/", "/")
        parts.append(f"{SEPARATOR}\nMSG: {short}\n{message_text(dep).rstrip(chr(10))}\n")
    return MessageSchema(msg_type, "".join(parts), _type_hash(msg_type))


def type_name_of(msg: object) -> str:
    """`pkg/msg/Type` of an rclpy message instance (from its generated module path)."""
    cls = type(msg)
    module = cls.__module__.split(".")
    if len(module) < 2 or module[1] != "msg":
        raise SchemaError(f"{cls.__qualname__} is not a generated ROS 2 message class")
    return f"{module[0]}/msg/{cls.__name__}"
