"""`interface show TYPE`: an installed .msg/.srv/.action definition, as `ros2 interface show`.

The text is the installed `share/<pkg>/<kind>/<Name>.<kind>` file of a ROS prefix
(AMENT_PREFIX_PATH, then this Python's prefix, where the PyPI wheels and xr1_msgs install).
Each field of a message type is followed by that type's definition, one tab deeper; comments
are shown for the top level only (`--all-comments`: everywhere, `--no-comments`: nowhere).
No ROS graph is involved.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from xr1_msgs_py.cli_common import CliError

_SEPARATORS = ("---",)  # between request/response (srv) and goal/result/feedback (action)


def _prefixes() -> list[Path]:
    roots = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [*roots, Path(sys.prefix)]


def interface_path(type_name: str) -> Path:
    parts = type_name.strip().split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv", "action") or not all(parts):
        raise CliError(f"Invalid name '{type_name}'. Expected three parts separated by '/', "
                       "e.g. std_msgs/msg/String")
    pkg, kind, name = parts
    for prefix in _prefixes():
        path = prefix / "share" / pkg / kind / f"{name}.{kind}"
        if path.is_file():
            return path
    if not any((prefix / "share" / pkg).is_dir() for prefix in _prefixes()):
        raise CliError(f"Unknown package '{pkg}'")
    raise CliError(f"Could not find the interface '{type_name}'")


class _Line:
    """One line of a definition, parsed as rosidl does (rosidl_adapter)."""

    def __init__(self, pkg: str, name: str, text: str) -> None:
        from rosidl_adapter.parser import parse_message_string

        self.text = text
        self.spec = None if text in _SEPARATORS else parse_message_string(pkg, name, text)

    @property
    def field(self) -> Any:
        return self.spec.fields[0] if self.spec is not None and self.spec.fields else None

    def is_comment(self) -> bool:
        # rosidl keeps no annotation for a bare '#', so test the text too.
        return self.text.lstrip().startswith("#")

    def without_trailing_comment(self) -> str:
        comment = self.field.annotations["comment"] if self.field is not None else []
        if not comment:
            return self.text
        return self.text[:self.text.rfind("#", 0, self.text.find(comment[0]))].rstrip()

    def nested_type(self) -> str | None:
        if self.field is None or "/" not in str(self.field.type):
            return None
        base = str(self.field.type)
        base = base[:base.find("[")] if self.field.type.is_array else base
        return base.replace("/", "/msg/")


def _lines(type_name: str) -> Iterator[_Line]:
    path = interface_path(type_name)
    pkg, _, name = type_name.split("/")
    try:
        with open(path) as f:
            for raw in f:
                yield _Line(pkg, name, raw.rstrip())
    except Exception as e:  # a definition rosidl cannot parse (InvalidSpecification, ...)
        raise CliError(f"cannot parse the definition of {type_name}: {e}") from None


def show(type_name: str, comments: bool, nested_comments: bool, depth: int = 0) -> Iterator[str]:
    """The lines `ros2 interface show` prints."""
    for line in _lines(type_name):
        text = line.text
        if not comments:
            if not text or line.is_comment():
                continue
            text = line.without_trailing_comment()
        yield "\t" * depth + text if text else ""
        nested = line.nested_type()
        if nested:
            yield from show(nested, nested_comments, nested_comments, depth + 1)


def run_show(args: argparse.Namespace) -> int:
    lines = list(show(args.type, comments=args.all_comments or not args.no_comments,
                      nested_comments=args.all_comments))
    print("\n".join(lines))
    return 0


def add_parsers(groups: Any) -> None:
    interface = groups.add_parser("interface", help="the ros2 interface verbs")
    verbs = interface.add_subparsers(dest="verb", required=True)
    show_ = verbs.add_parser("show", help="print a .msg/.srv/.action definition")
    show_.add_argument("type", help="e.g. geometry_msgs/msg/Twist, std_srvs/srv/Trigger")
    group = show_.add_mutually_exclusive_group()
    group.add_argument("--all-comments", action="store_true",
                       help="comments of the nested definitions too")
    group.add_argument("--no-comments", action="store_true", help="no comments, no blank lines")
    show_.set_defaults(offline=run_show)
