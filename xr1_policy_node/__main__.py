"""`python -m xr1_policy_node --config config/node.yaml [--checkpoint DIR]`: the policy node.

`--role fleet --set "robots=[robot1, robot2]"`: one inference node for several robots
(xr1_policy_node/fleet_node.py, docs/FLEET.md)."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading

NODE_NAME = "xr1_policy_node"


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node", description=__doc__)
    p.add_argument("--config", default="config/node.yaml", help="ROS 2 params YAML")
    p.add_argument("--checkpoint", help="checkpoint directory (overrides the config)")
    p.add_argument("--role", choices=("combined", "inference", "executor", "fleet"),
                   help="override the config's role")
    p.add_argument("--dry-run", action="store_true", help="compute everything, publish no command")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field (YAML value), e.g. --set worker=thread")
    return p.parse_args(argv)


def load_config(args: argparse.Namespace):
    from xr1_msgs_py.params import load_params
    from xr1_policy_node.paths import resolve_path
    from xr1_policy_node.runtime.config import NodeConfig, config_changes

    cfg = load_params(resolve_path(args.config), NODE_NAME, NodeConfig)
    changes = config_changes(cfg, args.set)
    if args.checkpoint:
        changes["checkpoint"] = args.checkpoint
    if args.role:
        changes["role"] = args.role
    if args.dry_run:
        changes["dry_run"] = True
    return dataclasses.replace(cfg, **changes)


def main(args: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from xr1_policy_node.runtime.config import resolve_auto
    from xr1_policy_node.runtime.rt_priority import request_fifo

    argv = sys.argv[1:] if args is None else args
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    own = argv[:argv.index("--ros-args")] if ros_args else argv
    try:
        cfg = load_config(parse_args(own))
    except (OSError, ValueError, TypeError) as e:
        print(f"xr1_policy_node: {e}", file=sys.stderr)
        return 2

    if cfg.role == "fleet":
        from xr1_policy_node.fleet_node import FleetNode as NodeClass
    else:
        from xr1_policy_node.node import PolicyNode as NodeClass

    # Our own SIGINT/SIGTERM handling: the context must stay up long enough to publish a
    # final hold command.
    rclpy.init(args=["xr1_policy_node", *ros_args],
               signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = None
    try:
        node = NodeClass(cfg)
        # Every callback is short (the policy runs in its own process), so one thread serves
        # them all; rclpy's MultiThreadedExecutor costs more Python time per callback than
        # it could save here.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if node.cfg.autostart:  # configure + activate now; else wait for a lifecycle manager
            node.trigger_configure()
            node.trigger_activate()
        # This thread runs every callback (the callback thread); at normal priority the OS preempts it while it
        # holds the GIL, and the control tick waits for it (NodeConfig.executor_priority).
        _, priority, _ = resolve_auto(node.cfg)  # -1: by the CPUs this process may use
        priority = priority if node.cfg.control_priority > 0 else 0
        if refused := request_fifo(priority):
            node.get_logger().warning(f"callback thread at normal priority: {refused}")
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            ctl = getattr(node, "ctl", None)  # the fleet role commands nothing
            published = ctl.command_stage.commands_published if ctl is not None else 0
            node.hold_and_close()
            node.get_logger().info(f"shut down: robot left holding; commands_published="
                                   f"{published}")
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
