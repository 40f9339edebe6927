"""`service call SERVICE TYPE [VALUES]`: `ros2 service call` on real rclpy.

Prints what ros2cli prints: `requester: making request: <request repr>`, then
`response:` and the response's repr. xr1 addition: `--timeout S` bounds the wait for the
service and for its answer (ros2cli waits for ever).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from xr1_msgs_py.cli_common import (
    CliError,
    CliNode,
    full_name,
    interface_class,
    message_from_yaml,
    positive_float,
)


def _request(args: argparse.Namespace) -> Any:
    cls = interface_class(args.service_type, "srv")
    return message_from_yaml(cls.Request, args.values)


def run_call(cli: CliNode, args: argparse.Namespace) -> int:
    cls = interface_class(args.service_type, "srv")
    request = _request(args)
    client = cli.node.create_client(cls, full_name(args.service_name))
    if not client.service_is_ready():
        print("waiting for service to become available...", flush=True)
        if not client.wait_for_service(timeout_sec=args.timeout):
            raise CliError(f"service {full_name(args.service_name)} is not offered "
                           f"(waited {args.timeout} s)")
    period = 1.0 / args.rate if args.rate else None
    while True:
        print(f"requester: making request: {request!r}\n", flush=True)
        started = time.monotonic()
        response = cli.result(client.call_async(request), args.timeout,
                              f"service {full_name(args.service_name)}")
        print(f"response:\n{response!r}\n", flush=True)
        if period is None or not cli.ok():
            return 0
        time.sleep(max(0.0, started + period - time.monotonic()))


def add_parsers(groups: Any) -> None:
    service = groups.add_parser("service", help="the ros2 service verbs")
    verbs = service.add_subparsers(dest="verb", required=True)
    call = verbs.add_parser("call", help="call a service")
    call.add_argument("service_name", help="e.g. /xr1_policy_node/reset_faults")
    call.add_argument("service_type", help="e.g. std_srvs/srv/Trigger")
    call.add_argument("values", nargs="?", default="{}", help="request as YAML, e.g. '{data: true}'")
    call.add_argument("-r", "--rate", type=positive_float, default=None,
                      help="repeat the call at this rate [Hz]")
    call.add_argument("--timeout", type=positive_float, default=None,
                      help="give up (exit 1) when the service or its answer takes longer")
    call.set_defaults(run=run_call, check=_request)
