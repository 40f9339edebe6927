"""`param list|get|set|describe|dump`: the `ros2 param` verbs, over the rcl_interfaces
parameter services every rclpy/rclcpp node offers (`<node>/get_parameters`, ...).

Output as ros2cli prints it. One difference: a refused `param set` exits 1 (ros2cli prints
the reason to stderr and exits 0), so a script can tell.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import yaml

from xr1_msgs_py.cli_common import (
    CliError,
    CliNode,
    add_spin_time,
    full_name,
    node_names,
    positive_float,
    settled,
    wait_for_node,
)

_TYPE_NAMES = ["not set", "boolean", "integer", "double", "string", "byte array",
               "boolean array", "integer array", "double array", "string array"]
# `param get` labels; value fields as ros2cli prints them (arrays as rclpy keeps them).
_GET_LABELS = [("Parameter not set.", None), ("Boolean value is:", "bool_value"),
               ("Integer value is:", "integer_value"), ("Double value is:", "double_value"),
               ("String value is:", "string_value"), ("Byte values are:", "byte_array_value"),
               ("Boolean values are:", "bool_array_value"),
               ("Integer values are:", "integer_array_value"),
               ("Double values are:", "double_array_value"),
               ("String values are:", "string_array_value")]


def _call(cli: CliNode, args: argparse.Namespace, srv_name: str, request: Any) -> Any:
    from rcl_interfaces import srv

    service = f"{full_name(args.node_name)}/{srv_name}"
    cls = getattr(srv, "".join(p.capitalize() for p in srv_name.split("_")))
    client = cli.node.create_client(cls, service)
    try:
        if not client.wait_for_service(timeout_sec=args.timeout):
            raise CliError(f"{service} is not offered (waited {args.timeout} s)")
        return cli.result(client.call_async(request), args.timeout, service)
    finally:
        cli.node.destroy_client(client)


def _names(cli: CliNode, args: argparse.Namespace, prefixes: list[str] | None = None) -> list[str]:
    from rcl_interfaces.srv import ListParameters

    response = _call(cli, args, "list_parameters", ListParameters.Request(prefixes=prefixes or []))
    return sorted(response.result.names)


def run_list(cli: CliNode, args: argparse.Namespace) -> int:
    from rcl_interfaces.srv import DescribeParameters

    if args.node_name:
        wait_for_node(cli.node, args.node_name, args.spin_time, args.include_hidden_nodes)
        targets = [full_name(args.node_name)]
    else:  # every node that offers the parameter services, as ros2cli
        def offering():
            services = {n for n, _ in cli.node.get_service_names_and_types()}
            return tuple(sorted(n for n in node_names(cli.node, args.include_hidden_nodes)
                                if f"{n}/list_parameters" in services)) or None
        targets = list(settled(offering, args.spin_time, settle=0.5) or ())
    for target in targets:
        target_args = argparse.Namespace(**{**vars(args), "node_name": target})
        names = _names(cli, target_args, args.param_prefixes)
        types = {}
        if args.param_type:
            described = _call(cli, target_args, "describe_parameters",
                              DescribeParameters.Request(names=names))
            types = {d.name: _TYPE_NAMES[d.type] for d in described.descriptors}
        if not args.node_name:
            print(f"{target}:")
        for name in names:
            print(f"  {name} (type: {types[name]})" if args.param_type else f"  {name}")
    return 0


def _get_values(cli: CliNode, args: argparse.Namespace, names: list[str]) -> list[Any]:
    from rcl_interfaces.srv import GetParameters

    values = _call(cli, args, "get_parameters", GetParameters.Request(names=names)).values
    if len(values) != len(names):  # rclpy answers nothing at all if one name is undeclared
        raise CliError("Parameter not set" if len(names) == 1 else
                       f"some of {names} are not set on {full_name(args.node_name)}")
    return list(values)


def run_get(cli: CliNode, args: argparse.Namespace) -> int:
    wait_for_node(cli.node, args.node_name, args.spin_time, args.include_hidden_nodes)
    value = _get_values(cli, args, [args.parameter_name])[0]
    if not 0 <= value.type < len(_GET_LABELS):
        raise CliError(f"Unknown parameter type '{value.type}'")
    label, field = _GET_LABELS[value.type]
    shown = None if field is None else getattr(value, field)
    if args.hide_type:
        print(shown)
    else:
        print(label, shown) if shown is not None else print(label)
    return 0


def run_set(cli: CliNode, args: argparse.Namespace) -> int:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import get_parameter_value

    wait_for_node(cli.node, args.node_name, args.spin_time, args.include_hidden_nodes)
    # The value's type is guessed from its YAML form, as ros2cli does: 3 is an integer,
    # 3.0 a double, true a boolean, [a, b] a string array, anything else a string.
    parameter = Parameter(name=args.parameter_name,
                          value=get_parameter_value(string_value=args.value))
    result = _call(cli, args, "set_parameters",
                   SetParameters.Request(parameters=[parameter])).results[0]
    if result.successful:
        print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
        return 0
    print("Setting parameter failed" + (f": {result.reason}" if result.reason else ""),
          file=sys.stderr)
    return 1


def run_describe(cli: CliNode, args: argparse.Namespace) -> int:
    from rcl_interfaces.srv import DescribeParameters

    wait_for_node(cli.node, args.node_name, args.spin_time, args.include_hidden_nodes)
    response = _call(cli, args, "describe_parameters",
                     DescribeParameters.Request(names=args.parameter_names))
    if len(response.descriptors) != len(args.parameter_names):
        raise CliError(f"some of {args.parameter_names} are not declared")
    for d in response.descriptors:
        print("Parameter name:", d.name)
        print("  Type:", _TYPE_NAMES[d.type])
        if d.description:
            print("  Description:", d.description)
        print("  Constraints:")
        if d.read_only:
            print("    Read only: true")
        ranges = list(d.floating_point_range) + list(d.integer_range)
        if ranges:
            print("    Min value:", ranges[0].from_value)
            print("    Max value:", ranges[0].to_value)
            if ranges[0].step:
                print("    Step:", ranges[0].step)
        if d.additional_constraints:
            print("    Additional constraints:", d.additional_constraints)
    return 0


def run_dump(cli: CliNode, args: argparse.Namespace) -> int:
    from rclpy.parameter import parameter_value_to_python

    wait_for_node(cli.node, args.node_name, args.spin_time, args.include_hidden_nodes)
    names = _names(cli, args)
    values = _get_values(cli, args, names) if names else []
    params: dict[str, Any] = {}
    for name, value in zip(names, values, strict=True):
        # 'a.b' nests as a: {b: ...}, the params-file form.
        *parents, leaf = name.split(".")
        where = params
        for part in parents:
            where = where.setdefault(part, {})
        where[leaf] = parameter_value_to_python(value)
    # ros2cli: yaml.dump (sorted keys, block style), then print's newline.
    print(yaml.dump({full_name(args.node_name): {"ros__parameters": params}},
                    default_flow_style=False))
    return 0


def add_parsers(groups: Any) -> None:
    param = groups.add_parser("param", help="the ros2 param verbs")
    verbs = param.add_subparsers(dest="verb", required=True)

    def verb(name: str, help_: str, run, node_optional: bool = False) -> argparse.ArgumentParser:
        p = verbs.add_parser(name, help=help_)
        p.add_argument("node_name", nargs="?" if node_optional else None,
                       help="full node name, e.g. /xr1_policy_node")
        p.add_argument("--include-hidden-nodes", action="store_true",
                       help="consider hidden nodes as well")
        p.add_argument("--timeout", type=positive_float, default=5.0,
                       help="wait this long for the parameter services and their answer (5 s)")
        add_spin_time(p)
        p.set_defaults(run=run)
        return p

    lst = verb("list", "names of a node's parameters (every node's without NODE)", run_list,
               node_optional=True)
    lst.add_argument("--param-prefixes", nargs="+", default=[],
                     help="only parameters with these prefixes")
    lst.add_argument("--param-type", action="store_true", help="print the type of each")
    get = verb("get", "a parameter's value", run_get)
    get.add_argument("parameter_name")
    get.add_argument("--hide-type", action="store_true", help="print the value only")
    st = verb("set", "set a parameter (type from the YAML form of VALUE)", run_set)
    st.add_argument("parameter_name")
    st.add_argument("value", help="e.g. true, 3, 3.0, text, '[1, 2]'")
    desc = verb("describe", "type, description and constraints of parameters", run_describe)
    desc.add_argument("parameter_names", nargs="+")
    verb("dump", "all parameters of a node as a params file (YAML on stdout)", run_dump)
