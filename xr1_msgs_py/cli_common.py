"""What the CLI verbs share: the user-error type, argument types, the CLI's own rclpy node,
waiting on the ROS graph, interface classes by name and message values from YAML."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from collections.abc import Callable
from typing import Any, TypeVar

import yaml

from xr1_msgs_py.msgtools import set_message_fields

T = TypeVar("T")


class CliError(Exception):
    """A user error: printed as one line, exit status 1."""


def positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def nonnegative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be non-negative, got {text}")
    return value


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def full_name(name: str) -> str:
    """Absolute graph name; the CLI runs in the root namespace, so `a/b` means `/a/b`."""
    return name if name.startswith("/") else "/" + name


def add_spin_time(parser: argparse.ArgumentParser, default: float = 5.0) -> None:
    parser.add_argument("--spin-time", type=positive_float, default=default,
                        help=f"longest wait for discovery, in seconds (default {default})")


class CliNode:
    """The CLI's rclpy node in a context of its own (so tests can call main() in-process
    next to other nodes), with an executor to spin it."""

    def __init__(self, name: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from xr1_msgs_py.transport import configure_fastdds

        configure_fastdds()
        self.context = rclpy.Context()
        rclpy.init(args=[sys.argv[0]], context=self.context)
        self.node = rclpy.create_node(name, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def ok(self) -> bool:
        return self.context.ok()

    def spin_until(self, done: Callable[[], bool], timeout: float | None) -> bool:
        """Spin until done() (True) or `timeout` seconds pass (False); None: no limit."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.ok() and not done():
            if deadline is not None and time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def result(self, future: Any, timeout: float | None, what: str) -> Any:
        """Result of a service/action future; CliError when it times out or raised."""
        if not self.spin_until(future.done, timeout):
            raise CliError(f"no answer to {what} within {timeout} s")
        if future.exception() is not None:
            raise CliError(f"{what} failed: {future.exception()!r}")
        return future.result()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def own_node_name(verb: str) -> str:
    # Leading '_': a hidden node, left out of `node list` as ros2cli's own nodes are.
    return f"_xr1_cli_{verb}_{os.getpid()}"


def settled(probe: Callable[[], T | None], timeout: float, settle: float = 0.3,
            complete: Callable[[T], bool] = lambda value: True) -> T | None:
    """Poll the ROS graph (filled by the middleware's discovery threads) until `probe()` gives
    a value other than None that stays the same for `settle` seconds and is `complete`, or
    `timeout` passes; returns the last value (None: never seen). A node's endpoints are
    discovered one after another, so the first sighting alone can be incomplete."""
    deadline = time.monotonic() + timeout
    last: T | None = None
    since = time.monotonic()
    while True:
        value = probe()
        now = time.monotonic()
        if value != last:
            last, since = value, now
        if last is not None and now - since >= settle and complete(last):
            return last
        if now > deadline:
            return last
        time.sleep(0.05)


def node_names(node: Any, include_hidden: bool = False) -> list[str]:
    """Full names of the nodes in the graph (hidden ones, `_name`, only on request)."""
    names = []
    for name, ns in node.get_node_names_and_namespaces():
        if include_hidden or (name and not name.startswith("_")):
            names.append(ns + ("" if ns.endswith("/") else "/") + name)
    return names


def split_node_name(name: str) -> tuple[str, str]:
    """`/ns/name` -> (name, '/ns'), `/name` -> (name, '/')."""
    namespace, _, base = full_name(name).rpartition("/")
    return base, namespace or "/"


def wait_for_node(node: Any, name: str, spin_time: float, include_hidden: bool = False) -> None:
    target = full_name(name)
    if settled(lambda: True if target in node_names(node, include_hidden) else None,
               spin_time, settle=0.0) is None:
        raise CliError(f"Node not found: {target}")


def interface_class(type_name: str, kind: str) -> type:
    """Generated class of `pkg/<kind>/Name` (or `pkg/Name`); kind is 'msg', 'srv' or 'action'."""
    parts = type_name.strip("/").split("/")
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or parts[1] != kind or not all(parts):
        raise CliError(f"invalid {_KIND_WORD[kind]} type {type_name!r}: expected "
                       f"'pkg/{kind}/Name' or 'pkg/Name'")
    pkg, _, name = parts
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ModuleNotFoundError:
        raise CliError(f"unknown {_KIND_WORD[kind]} type {type_name!r}: no installed "
                       f"{_KIND_WORD[kind]} package {pkg!r}") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not all(hasattr(cls, p) for p in _KIND_PARTS[kind]):
        known = sorted(n for n in dir(module) if not n.startswith("_") and n[0].isupper()
                       and all(hasattr(getattr(module, n), p) for p in _KIND_PARTS[kind]))
        raise CliError(f"unknown {_KIND_WORD[kind]} type {type_name!r}: {pkg} has {known}")
    return cls


_KIND_WORD = {"msg": "message", "srv": "service", "action": "action"}
_KIND_PARTS = {"msg": ("get_fields_and_field_types",), "srv": ("Request", "Response"),
               "action": ("Goal", "Result", "Feedback")}


def message_from_yaml(cls: type, text: str) -> Any:
    """A `cls` message filled from YAML values such as "{data: hi}" (ros2cli's grammar)."""
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise CliError(f"values are not valid YAML: {' '.join(str(e).split())}") from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise CliError(f"values must be a YAML mapping such as \"{{data: hi}}\", got {text!r}")
    msg = cls(check_fields=True)
    set_message_fields(msg, values)
    return msg
