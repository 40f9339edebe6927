"""Typed ROS 2 params files: YAML -> frozen dataclasses -> declared ROS parameters.

A params file is the standard ROS 2 one (what `--ros-args --params-file` takes)::

    xr1_policy_node:            # node name ("/**" sections apply to every node)
      ros__parameters:
        control_rate_hz: 100.0
        topics:                 # a nested dataclass = a nested mapping ...
          ego: /camera/ego/image_raw
        topics.left: /cam/left  # ... or dotted names, as ROS allows

Describe it with frozen dataclasses (field types: bool, int, float, str, tuple[T, ...] of
those, or another such dataclass; `metadata={"help": ...}`, else the comment beside or
above the field, becomes the parameter description; `__post_init__` may validate further)::

    @dataclass(frozen=True)
    class Topics:
        ego: str = "/camera/ego/image_raw"
        left: str = "/camera/left_wrist/image_raw"

    @dataclass(frozen=True)
    class NodeParams:
        control_rate_hz: float = field(default=100.0, metadata={"help": "control tick, Hz"})
        topics: Topics = Topics()

    params = load_params("config/node.yaml", "xr1_policy_node", NodeParams)
    params = declare_params(node, params)  # in the node: `-p topics.ego:=/x` overrides apply
    # live={"control_rate_hz"}: that one may change while the node runs, the rest read-only

Keys missing from the file take the dataclass default (a field without a default is
required). An unknown key, a wrong type, a missing file, bad YAML or a missing node section
raise ParamsError naming the file, the dotted key and the expected type. An int is
accepted for a float field in files; ROS itself types `-p rate:=30` as an integer, so an
override of a float parameter must be written `30.0` (ParamsError says so).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Collection
from pathlib import Path
from typing import Any, TypeVar

import yaml

from xr1_msgs_py.docs_tables import field_comments

T = TypeVar("T")
_SCALARS = (bool, int, float, str)


class ParamsError(ValueError):
    """A params file (or a ROS parameter override) that does not fit its dataclass."""


def _type_name(tp: Any) -> str:
    if _is_tuple(tp):
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    return getattr(tp, "__name__", str(tp))


def _is_tuple(tp: Any) -> bool:
    return typing.get_origin(tp) in (tuple, list)


def _hints(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        ok = (tp in _SCALARS or dataclasses.is_dataclass(tp) or (
            _is_tuple(tp) and typing.get_args(tp)[0] in _SCALARS
            and typing.get_args(tp)[1:] in ((), (Ellipsis,))))
        if not ok or isinstance(tp, types.UnionType):
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported params field type {tp!r}")
    return hints


def _coerce(value: Any, tp: Any, where: str, key: str) -> Any:
    """`value` checked against the field type `tp`; float fields accept ints."""
    def bad() -> ParamsError:
        return ParamsError(f"{where}: key '{key}': expected {_type_name(tp)}, "
                           f"got {type(value).__name__} ({value!r})")

    if _is_tuple(tp):
        if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
            raise bad()
        (item,) = typing.get_args(tp)[:1]
        return tuple(_coerce(v, item, where, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise bad()
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        return float(value)
    if tp is str:
        if isinstance(value, bool):  # a YAML true / false where the field takes text (auto | true | false)
            return "true" if value else "false"
        if not isinstance(value, str):
            raise bad()
        return value
    raise bad()


def _flatten(tree: dict[str, Any], prefix: str, out: dict[str, Any], where: str) -> None:
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten(value, name + ".", out, where)
        else:
            out[name] = value


def _build(cls: type[T], flat: dict[str, Any], prefix: str, used: set[str], where: str) -> T:
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        tp = _hints(cls)[f.name]
        key = prefix + f.name
        if dataclasses.is_dataclass(tp):
            if any(k.startswith(key + ".") for k in flat) or key in flat:
                if key in flat:
                    raise ParamsError(f"{where}: key '{key}': expected a mapping ({tp.__name__})")
                kwargs[f.name] = _build(tp, flat, key + ".", used, where)
        elif key in flat:
            used.add(key)
            kwargs[f.name] = _coerce(flat[key], tp, where, key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ParamsError(f"{where}: key '{key}' ({_type_name(tp)}) is required")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ParamsError(f"{where}: {prefix or cls.__name__}: {e}") from None


def _leaf_names(cls: type, prefix: str = "") -> list[str]:
    names = []
    for f in dataclasses.fields(cls):
        tp = _hints(cls)[f.name]
        if dataclasses.is_dataclass(tp):
            names += _leaf_names(tp, f"{prefix}{f.name}.")
        else:
            names.append(prefix + f.name)
    return names


def from_dict(cls: type[T], values: dict[str, Any], where: str = "params") -> T:
    """A `cls` from a (nested or dotted) dict of parameter values, checked as in a file."""
    flat: dict[str, Any] = {}
    _flatten(values, "", flat, where)
    used: set[str] = set()
    result = _build(cls, flat, "", used, where)
    unknown = sorted(set(flat) - used)
    if unknown:
        raise ParamsError(f"{where}: unknown key '{unknown[0]}' for {cls.__name__}; "
                          f"known keys: {_leaf_names(cls)}")
    return result


def load_params(path: str | Path, node_name: str, cls: type[T]) -> T:
    """The `node_name` section of the ROS 2 params file `path`, as a `cls` instance."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ParamsError(f"{path}: params file not found") from None
    except yaml.YAMLError as e:
        raise ParamsError(f"{path}: bad YAML: {' '.join(str(e).split())}") from None
    if not isinstance(doc, dict):
        raise ParamsError(f"{path}: expected a mapping of node names to 'ros__parameters'")
    names = ("/**", node_name.lstrip("/"), "/" + node_name.lstrip("/"))
    sections = [doc[n] for n in names if n in doc]
    if not sections:
        raise ParamsError(f"{path}: no section for node '{node_name}'; file has {sorted(doc)}")
    merged: dict[str, Any] = {}
    for section in sections:
        if not isinstance(section, dict) or set(section) != {"ros__parameters"}:
            raise ParamsError(f"{path}: the section of '{node_name}' must hold exactly "
                              "'ros__parameters'")
        if not isinstance(section["ros__parameters"], dict):
            raise ParamsError(f"{path}: '{node_name}.ros__parameters' must be a mapping")
        _flatten(section["ros__parameters"], "", merged, str(path))
    return from_dict(cls, merged, str(path))


def _descriptions(cls: type) -> dict[str, str]:
    """Field name -> `metadata["help"]`, else the field's comment in the source."""
    try:
        comments = field_comments(cls)
    except (OSError, TypeError):  # no source to read (a class made at run time)
        comments = {}
    return {f.name: f.metadata.get("help", comments.get(f.name, "")) for f in dataclasses.fields(cls)}


def _leaves(obj: Any, prefix: str = "") -> list[tuple[str, Any, Any, str]]:
    """(dotted name, type, value, description) of every scalar / list field, depth first."""
    out = []
    hints, descriptions = _hints(type(obj)), _descriptions(type(obj))
    for f in dataclasses.fields(obj):
        tp, value = hints[f.name], getattr(obj, f.name)
        if dataclasses.is_dataclass(tp):
            out += _leaves(value, f"{prefix}{f.name}.")
        else:
            out.append((prefix + f.name, tp, value, descriptions[f.name]))
    return out


def declare_params(node: Any, params: T, live: Collection[str] | None = None) -> T:
    """Declare every field of `params` as a typed ROS parameter of `node`, read them back.

    Values in `params` are the defaults; parameter overrides given to the node (`--ros-args
    -p key:=value`, `--params-file`) win. Returns a new instance of the same dataclass,
    checked like a file. Names are dotted ("topics.ego").

    `live`: the names that may change while the node runs (its set-parameters callback
    applies them); every other parameter is declared read-only, so rclpy refuses to change it
    and says why. None: none is read-only.

    A parameter the node has already (rclpy's own use_sim_time) keeps rclpy's descriptor and
    takes the value in `params` unless the command line gave it one.
    """
    from rclpy.exceptions import InvalidParameterTypeException
    from rclpy.parameter import Parameter

    ros_types = {bool: Parameter.Type.BOOL, int: Parameter.Type.INTEGER,
                 float: Parameter.Type.DOUBLE, str: Parameter.Type.STRING}
    where = f"ROS parameters of node '{node.get_name()}'"
    given = getattr(node, "_parameter_overrides", {})  # rclpy's, from --ros-args
    values: dict[str, Any] = {}
    for name, tp, value, description in _leaves(params):
        value = _coerce(value, tp, f"{type(params).__name__} defaults", name)  # 100 -> 100.0
        if _is_tuple(tp):
            ptype = Parameter.Type[ros_types[typing.get_args(tp)[0]].name + "_ARRAY"]
            value = list(value)
        else:
            ptype = ros_types[tp]
        try:
            if node.has_parameter(name):
                if name not in given:
                    result = node.set_parameters([Parameter(name, ptype, value)])[0]
                    if not result.successful:
                        raise ParamsError(f"{where}: key '{name}': {result.reason}")
                param = node.get_parameter(name)
            else:
                read_only = live is not None and name not in live
                param = _declare_one(node, name, ptype, value, description, read_only)
        except InvalidParameterTypeException as e:
            hint = " (write a float with a decimal point, e.g. 30.0)" if tp is float else ""
            raise ParamsError(f"{where}: key '{name}': expected {_type_name(tp)}{hint}: {e}") from None
        values[name] = param.value
    return from_dict(type(params), values, where)


def _declare_one(node: Any, name: str, ptype: Any, value: Any, description: str,
                 read_only: bool) -> Any:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.parameter import Parameter

    descriptor = ParameterDescriptor(name=name, type=ptype.value, description=description,
                                     read_only=read_only)
    if not isinstance(value, list) or value:
        return node.declare_parameter(name, value, descriptor)
    # An empty list has no type of its own (rclpy would make it a byte array): declare it by
    # type, set it to [] unless overridden (an unset parameter makes get_parameters answer
    # nothing, so `param dump` fails), then make it read-only as described (a read-only one
    # could not be set).
    param = node.declare_parameter(name, ptype, ParameterDescriptor(name=name,
                                                                    description=description))
    if param.type_ == Parameter.Type.NOT_SET:
        node.set_parameters([Parameter(name, ptype, [])])
    node.set_descriptor(name, descriptor)
    return node.get_parameter(name)
