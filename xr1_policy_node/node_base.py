"""What the single node (node.py) and the fleet node (fleet_node.py) share at the node level:
the managed-node base (parameters, live changes, refused transitions, the robot description,
the clock), the worker's construction, and the check of the checkpoint's action rate. Per
robot state lives in robot_channel.py.
"""

from __future__ import annotations

import dataclasses
import math
import threading

from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.parameter import Parameter

from xr1_msgs_py.params import declare_params
from xr1_msgs_py.stamps import stamp_to_sec
from xr1_policy_node.paths import resolve_path
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.jobs import PolicySpec
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.supervisor import WorkerSupervisor
from xr1_policy_node.runtime.worker import ProcessWorker, ThreadWorker

NODE_NAME = "xr1_policy_node"
# What `ros2 param set` may change while the node runs (applied between ticks); every other
# parameter is declared read-only and fixed at start-up.
LIVE_PARAMETERS = ("dry_run", "degrade_policy", "trigger_remaining", "max_prefix_steps",
                   "min_chunk_clock_scale")


class ServingNode(LifecycleNode):
    """A managed node serving the policy: `cfg` from the ROS parameters (LIVE_PARAMETERS
    change while it runs, through `_apply_config`), the robot description, one `lock` that the
    callbacks of different groups share the controllers under."""

    def __init__(self, cfg: NodeConfig, node_name: str, context=None) -> None:
        # No constructor override for use_sim_time: rclpy would apply it over the command line.
        super().__init__(node_name, context=context)
        from xr1_policy_node.kinematics import RobotDescription

        self.cfg = cfg = declare_params(self, cfg, live=LIVE_PARAMETERS)
        self._check_role(cfg.role)  # a ROS parameter may have set it
        self.add_on_set_parameters_callback(self._on_set_parameters)
        refuse_invalid_transitions(self)
        self.desc_path = resolve_path(cfg.robot_description)
        self.desc = RobotDescription.load(self.desc_path)
        self.joint_names = tuple(self.desc.joint_order)
        self.layout = str(self.desc.action_layout.version)
        self.lock = threading.Lock()
        self._rate_checked = False

    def _check_role(self, role: str) -> None:
        """Raise ValueError for a role this node does not serve."""

    def _apply_config(self, cfg: NodeConfig) -> None:
        """Hand live parameter changes to the controllers (called under `lock`)."""

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def stamp(self, header, now: float) -> float:
        return now if self.cfg.time_base == "receive" else stamp_to_sec(header.stamp)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Apply live parameters atomically (all or none, between two ticks); refuse the rest
        with a reason. rclpy itself refuses read-only ones and type changes before this."""
        try:
            new, changes = live_config(self.cfg, params)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=str(e))
        with self.lock:
            self.cfg = new
            self._apply_config(new)
        self.get_logger().info("parameters set: " + ", ".join(f"{k}={v!r}" for k, v in changes.items()))
        return SetParametersResult(successful=True)

    def check_action_rate(self, info: dict) -> None:
        """Once the worker said what it loaded (`info`, {} before): warn once when the
        checkpoint records an action rate other than chunk_rate_hz."""
        if self._rate_checked or not info:
            return
        self._rate_checked = True
        if why := rate_mismatch(self.cfg.chunk_rate_hz, info.get("action_rate_hz", 0.0)):
            self.get_logger().warning(why)


def rate_mismatch(chunk_rate_hz: float, action_rate_hz: float) -> str:
    """Why `chunk_rate_hz` (the node plays a chunk's actions at it) does not fit a checkpoint
    trained at `action_rate_hz` ("" when it fits or the rate is unknown: 0, older checkpoints
    and converted release ones record none).

    Warned, not refused: the node still runs a mismatched policy as configured (at another
    speed than it was trained at), since a deliberate experiment (slowed playback) or a
    checkpoint whose rate was recorded wrongly should not need a code change to serve; the
    warning names both rates and the fix."""
    if not (action_rate_hz > 0 and math.isfinite(action_rate_hz)):
        return ""
    if math.isclose(chunk_rate_hz, action_rate_hz, rel_tol=1e-3):
        return ""
    return (f"chunk_rate_hz {chunk_rate_hz:g} Hz differs from the checkpoint's action rate "
            f"{action_rate_hz:g} Hz: its chunks play {chunk_rate_hz / action_rate_hz:.2f}x as "
            f"fast as trained (--set chunk_rate_hz={action_rate_hz:g} to match)")


def make_supervisor(cfg: NodeConfig, desc_path: str, slots: int = 1,
                    camera_topics: dict[str, str] | None = None,
                    camera_node: tuple[str, str] = ("xr1_camera_feed", "/")) -> WorkerSupervisor:
    """The worker of a node; `slots`: robots whose requests one batch holds (fleet role);
    `camera_topics` (resolved names): the process worker subscribes to the cameras itself."""
    spec = PolicySpec(robot_description=desc_path, checkpoint=resolve_path(cfg.checkpoint),
                      scripted=cfg.scripted_policy, extra_delay_s=cfg.inference_extra_delay_s,
                      solve_only=cfg.role == "executor", torch_threads=cfg.torch_threads,
                      nice=cfg.worker_nice, device=cfg.device, dtype=cfg.dtype)
    keys = () if cfg.role == "executor" else CAMERA_KEYS

    def factory():
        if cfg.worker == "thread":
            return ThreadWorker(spec)
        return ProcessWorker(spec, keys, (cfg.image_height, cfg.image_width), slots,
                             camera_topics, camera_node)

    return WorkerSupervisor(factory, cfg.inference_timeout_s, cfg.worker_start_timeout_s)


def live_config(cfg: NodeConfig, params: list[Parameter]) -> tuple[NodeConfig, dict]:
    """(cfg with the live parameter changes, {name: value}); raises ValueError with the reason
    they are refused: only LIVE_PARAMETERS change while a node runs, each of its field's type,
    in range."""
    changes = {}
    for p in params:
        if p.name not in LIVE_PARAMETERS:
            raise ValueError(f"{p.name} cannot change while the node runs; "
                             f"live: {', '.join(LIVE_PARAMETERS)}")
        want = type(getattr(cfg, p.name))
        value = float(p.value) if want is float and isinstance(p.value, int) else p.value
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise ValueError(f"{p.name} must be {want.__name__}, got {type(p.value).__name__}")
        changes[p.name] = value
    try:
        return dataclasses.replace(cfg, **changes), changes  # NodeConfig checks ranges
    except TypeError as e:
        raise ValueError(str(e)) from e


def refuse_invalid_transitions(node: LifecycleNode) -> None:
    """rclpy (Jazzy) raises out of its change_state service on a transition the current
    state does not have (e.g. activate while unconfigured), which ends the executor's spin:
    answer such a request with success = false instead, as rclcpp does."""
    service = node._service_change_state
    inner = service.callback

    def guarded(request, response):
        try:
            return inner(request, response)
        except Exception as e:  # rclpy's RCLError "Transition is not registered"
            node.get_logger().warning(f"lifecycle transition {request.transition.id} refused "
                                      f"in state {node._state_machine.current_state[1]}: {e}")
            response.success = False
            return response

    service.callback = guarded
