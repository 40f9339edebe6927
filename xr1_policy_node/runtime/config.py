"""Typed, frozen configuration of the policy node (loaded from config/node.yaml).

Every field says what it means and its unit; ``__post_init__`` rejects values that would make
the node unsafe or meaningless, naming the field.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, fields

from xr1_msgs_py import topics

ROLES = ("combined", "inference", "executor", "fleet")
# A robot of the fleet role: a ROS namespace (tokens of letters, digits and "_", not starting
# with a digit, no "__"), without the leading "/".
ROBOT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
WORKER_KINDS = ("process", "thread")
DEGRADE_POLICIES = ("slow", "hold")


@dataclass(frozen=True)
class NodeConfig:
    # "combined": inference and execution in one node; "inference": publish /xr1/action_chunk
    # only (GPU box); "executor": consume /xr1/action_chunk and drive the robot; "fleet": the
    # inference role for every robot namespace in `robots`, their requests batched.
    role: str = "combined"
    # Fleet role: the robot namespaces it serves (e.g. [robot1, robot2]: /robot1/joint_states
    # in, /robot1/xr1/action_chunk out). Empty for every other role.
    robots: tuple[str, ...] = ()
    # Fleet role: requests falling due within this window go to the model as one batch; no
    # request waits longer for others [s].
    batch_window_s: float = 0.005
    # Fleet role: most requests in one batch (0: every robot); the rest go next, oldest first.
    batch_max_size: int = 0
    # Run the lifecycle transitions configure + activate at start-up (false: stay
    # unconfigured until a lifecycle manager asks, e.g. `ros2 lifecycle set`).
    autostart: bool = True
    # Checkpoint directory of the policy (empty: must be given by --checkpoint; unused by the
    # executor role).
    checkpoint: str = ""
    # Scripted stand-in policy instead of a checkpoint (tests, benchmarks): wave | still |
    # nan_after:N | nan_once:N | raise_after:N | sleep:S (see runtime/scripted_policy.py). Empty: none.
    scripted_policy: str = ""
    # Robot description YAML (joint order, limits, action layout), relative to the repo root
    # or absolute.
    robot_description: str = "config/robots/xr1_bimanual/robot.yaml"
    # Control tick rate [Hz]: ruckig update + one JointTrajectory/Twist command per tick.
    control_rate_hz: float = 100.0
    # Rate of actions inside a chunk [Hz] (action_dt = 1 / chunk_rate_hz) when the policy does
    # not say otherwise.
    chunk_rate_hz: float = 30.0
    # Start the next inference when fewer than this many actions of the current chunk remain.
    trigger_remaining: int = 10
    # Trained prefix budget: the most committed actions the model was trained to take as a
    # clean prefix (XR-0: 1..6). Latency beyond budget * action_dt triggers degradation.
    # 0: no prefix is handed to the model (chunks still splice by timestamps); latency is then
    # allowed up to trigger_remaining steps, when the current chunk would run out.
    max_prefix_steps: int = 6
    # What to do when inference latency exceeds the prefix budget: "slow" scales the chunk
    # clock down (never below min_chunk_clock_scale, then holds); "hold" stops and waits.
    degrade_policy: str = "slow"
    # Lowest chunk clock scale in "slow" degradation (1.0 = real time).
    min_chunk_clock_scale: float = 0.3
    # IK off the latency path: the worker answers once it has solved the steps due within the
    # latency estimate plus this many, and sends the rest of the joint plan after it.
    # 0: the whole chunk is solved before the answer.
    plan_ahead_steps: int = 4
    # Expected image size of every camera [px]; frames of another size are rejected.
    image_width: int = 224
    image_height: int = 224
    # A camera frame older than this (receive time, node clock) makes the camera stale [s].
    camera_staleness_s: float = 0.5
    # A joint state older than this makes joint_states stale -> hold [s].
    joint_state_staleness_s: float = 0.2
    # Largest |camera stamp - joint state stamp| for an observation to be formed [s].
    camera_state_tolerance_s: float = 0.25
    # Longest accepted instruction in UTF-8 bytes; longer ones are rejected (not truncated).
    max_instruction_bytes: int = 1024
    # Task detector (std_msgs/Bool, latched) that ends an execute_instruction goal with
    # success; the sim bridge publishes it. "" = none: goals run until cancelled, replaced or
    # timed out.
    success_topic: str = topics.SIM_SUCCESS
    # Compute everything but publish no command (JointTrajectory / Twist).
    dry_run: bool = False
    # Where inference runs: "process" (own process, images via shared memory) or "thread"
    # (same process; only for comparison in the benchmark: it holds the GIL).
    worker: str = "process"
    # "true": the process worker subscribes to the cameras itself, so images never enter the
    # process that ticks at 100 Hz (runtime/camera_feed.py); "false": the node subscribes and
    # hands the images over through shared memory (the thread worker and the fleet role always
    # do); "auto" (default): true where this process may use AUTO_MIN_CPUS or more CPUs, false
    # below (see executor_priority for what both cost on a 2-core machine; resolve_auto).
    cameras_in_worker: str = "auto"
    # Extra delay added after each inference [s]: emulates a slower accelerator in tests.
    inference_extra_delay_s: float = 0.0
    # CPU threads torch may use for inference (0: torch's default, one per core). 1 by default:
    # on a 2-core machine shared with the control loop and the sim, 2 threads made the tiny
    # model's prefix 10-30x slower (OpenMP threads waiting on each other), 1 thread did not.
    torch_threads: int = 1
    # Where the policy runs: "auto" (the first CUDA GPU if torch sees one, else the CPU),
    # "cpu", "cuda" or "cuda:N". A GPU that is not there fails the load with a clear fault.
    device: str = "auto"
    # Weights dtype on that device: "" keeps the checkpoint's (the release: bfloat16), else
    # float32 | bfloat16 | float16.
    dtype: str = ""
    # SCHED_FIFO priority of the wall-clock control thread (1..99; 0: normal scheduling), as
    # ros2_control's update loop asks for. Needs CAP_SYS_NICE or an rtprio limit
    # (/etc/security/limits.conf); if refused the node warns and runs at normal priority.
    control_priority: int = 50
    # SCHED_FIFO priority of the callback thread, the one rclpy's executor runs every callback
    # on (0: normal), below control_priority. The tick needs the GIL, and that thread holds it
    # in each callback: at normal priority the OS preempts it mid-callback for the sim and the
    # worker, and the tick waits (a priority inversion). Node bench, 2-core machine: p99 control
    # period 10.9 ms with 10 and cameras_in_worker, 13.3 ms with neither. Off by default:
    # through the node with xr1-small on that machine (10 seeds a run) inference p50 was 112 ms
    # with neither and 140-148 ms with either or both, as the worker lost CPU to the node: on
    # where the worker has cores of its own. -1 (default): auto, AUTO_EXECUTOR_PRIORITY where
    # this process may use AUTO_MIN_CPUS or more CPUs, 0 below (resolve_auto). Applied only
    # with control_priority > 0.
    executor_priority: int = -1
    # Niceness added to the inference worker process (0..19). 0 by default: SCHED_FIFO already
    # lets the control thread preempt the worker, and a niced worker starves behind any other
    # busy process, so inference goes over budget and the node degrades (measured in the
    # split-deployment test while a training run shared the machine). Without SCHED_FIFO it
    # did not help the control period either (node bench: 14.9 ms p99 vs 14.7 ms unniced).
    worker_nice: int = 0
    # Follow /clock (sim time). Declared by rclpy itself; set here so one YAML says it all.
    use_sim_time: bool = False
    # Time base of observations: "stamp" = message header stamps (they are on the node's
    # clock: sim time with the sim, synced clocks on a robot); "receive" = node clock at
    # receipt (for sensors on an unsynced clock).
    time_base: str = "stamp"
    # Rate of /xr1/status and /diagnostics [Hz].
    status_rate_hz: float = 5.0
    # Seconds given to the worker process to load the checkpoint before it is a fault.
    worker_start_timeout_s: float = 120.0
    # Inference taking longer than this is a fault: the request is abandoned, the robot holds.
    inference_timeout_s: float = 10.0
    # Publish the base command as geometry_msgs/TwistStamped (stamped like the trajectory,
    # frame base_link), as Jazzy's ros2_controllers mobile bases take it, instead of Twist.
    cmd_vel_stamped: bool = False
    # Publish each chunk's planned EE paths (xr1/plan/left|right, xr1/plan/markers) and the
    # EE paths of the last seconds (xr1/executed/left|right) for RViz / Foxglove, built and
    # sent by a process of their own, off the control process (plan_publisher.py). Roles that
    # drive the robot only.
    publish_plans: bool = True
    # Frame id of the planned and executed paths: the robot's base frame as the TF publisher
    # names it (with the bridge's frame_prefix, e.g. robot1/base_link).
    plan_frame_id: str = "base_link"
    # Lead time of each JointTrajectory command [s]: its point's time_from_start.
    command_lead_s: float = 0.02
    # A second point after the command's, where the joints brake to rest over this many
    # seconds [s]: a command that arrives up to this late is followed (and brakes) instead of
    # rejected as ended before it arrived, as JTC rejects it; an on-time one is replaced by
    # the next tick's before its first point is reached. 0: the command's point alone.
    command_brake_s: float = 0.1
    # Samples kept for latency percentiles.
    latency_window: int = 200

    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> ValueError:
            return ValueError(f"node config: {name}={getattr(self, name)!r}: {why}")

        if self.role not in ROLES:
            raise bad("role", f"must be one of {ROLES}")
        self._check_robots(bad)
        if self.worker not in WORKER_KINDS:
            raise bad("worker", f"must be one of {WORKER_KINDS}")
        if self.time_base not in ("stamp", "receive"):
            raise bad("time_base", "must be 'stamp' or 'receive'")
        if self.degrade_policy not in DEGRADE_POLICIES:
            raise bad("degrade_policy", f"must be one of {DEGRADE_POLICIES}")
        for name in ("control_rate_hz", "chunk_rate_hz", "status_rate_hz"):
            if not getattr(self, name) > 0:
                raise bad(name, "must be > 0")
        if self.chunk_rate_hz > self.control_rate_hz:
            raise bad("chunk_rate_hz", "must not exceed control_rate_hz")
        for name in ("trigger_remaining", "image_width", "image_height",
                     "max_instruction_bytes", "latency_window"):
            if getattr(self, name) < 1:
                raise bad(name, "must be >= 1")
        if self.max_prefix_steps < 0:
            raise bad("max_prefix_steps", "must be >= 0")
        if self.plan_ahead_steps < 0:
            raise bad("plan_ahead_steps", "must be >= 0 (0: solve the whole chunk first)")
        if not 0.0 < self.min_chunk_clock_scale <= 1.0:
            raise bad("min_chunk_clock_scale", "must be in (0, 1]")
        for name in ("camera_staleness_s", "joint_state_staleness_s", "camera_state_tolerance_s",
                     "worker_start_timeout_s", "inference_timeout_s", "command_lead_s"):
            if not getattr(self, name) > 0:
                raise bad(name, "must be > 0")
        if self.inference_extra_delay_s < 0:
            raise bad("inference_extra_delay_s", "must be >= 0")
        if not self.command_brake_s >= 0:
            raise bad("command_brake_s", "must be >= 0 (0: no rest point)")
        if not 0 <= self.control_priority <= 99:
            raise bad("control_priority", "must be in 0..99 (0: normal scheduling)")
        if self.cameras_in_worker not in ("auto", "true", "false"):
            raise bad("cameras_in_worker", "must be auto, true or false")
        if not -1 <= self.executor_priority <= 99:
            raise bad("executor_priority", "must be in 0..99 (0: normal scheduling) or -1 (auto)")
        if self.control_priority and self.executor_priority >= self.control_priority:
            raise bad("executor_priority", "must be below control_priority: the tick comes first")
        if not 0 <= self.worker_nice <= 19:
            raise bad("worker_nice", "must be in 0..19")
        if not re.fullmatch(r"auto|cpu|cuda(:\d+)?", self.device):
            raise bad("device", "must be auto, cpu, cuda or cuda:N")
        if self.dtype not in ("", "float32", "bfloat16", "float16"):
            raise bad("dtype", "must be '', float32, bfloat16 or float16")
        if self.torch_threads < 0:
            raise bad("torch_threads", "must be >= 0 (0: torch's default)")

    def _check_robots(self, bad) -> None:
        robots = tuple(str(r).lstrip("/") if isinstance(r, str) else r for r in self.robots)
        object.__setattr__(self, "robots", robots)  # a list from YAML / ROS, "/robot1"
        if self.role != "fleet":
            if robots:
                raise bad("robots", "only the fleet role serves robots (--role fleet)")
            return
        if not robots:
            raise bad("robots", "the fleet role needs at least one robot namespace")
        for r in robots:
            if not isinstance(r, str) or not ROBOT_NAME.fullmatch(r) or "__" in r:
                raise bad("robots", f"{r!r} is not a valid ROS namespace (letters, digits, "
                                    "'_', '/' between tokens; no token starts with a digit)")
        if len(set(robots)) != len(robots):
            raise bad("robots", "robot namespaces must be unique")
        if self.batch_window_s < 0:
            raise bad("batch_window_s", "must be >= 0")
        if self.batch_max_size < 0:
            raise bad("batch_max_size", "must be >= 0 (0: every robot)")

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def action_dt(self) -> float:
        """Seconds between two actions of a chunk (not the model's Euler step, XR1Config.step_dt)."""
        return 1.0 / self.chunk_rate_hz


def config_changes(cfg, items: list[str]) -> dict:
    """`--set KEY=VALUE` items -> {field: value} for dataclasses.replace(cfg, ...): YAML values
    of each field's type (an int for a float, a list for a tuple, null for "")."""
    import yaml

    changes = {}
    names = {f.name for f in fields(cfg)}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in names:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE with KEY one of "
                             f"{sorted(names)}")
        val = yaml.safe_load(value)
        want = type(getattr(cfg, key))
        if want is tuple and isinstance(val, list):  # robots=[robot1, robot2]
            val = tuple(val)
        if want is float and isinstance(val, int):
            val = float(val)
        if want is str and val is None:
            val = ""
        elif want is str and not isinstance(val, str):  # text as typed: auto, true, 10 ...
            val = value
        if not isinstance(val, want):
            raise SystemExit(f"--set {key}: expected {want.__name__}, got {value!r}")
        changes[key] = val
    return changes


# "auto" (cameras_in_worker) and -1 (executor_priority): on where the process may use this many
# CPUs. Below it the worker, the node and the sim share too few cores: either option took CPU
# from the worker (inference p50 112 -> 140-148 ms on 2 cores, NodeConfig above).
AUTO_MIN_CPUS = 4
AUTO_EXECUTOR_PRIORITY = 10


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask: a container's or taskset's limit)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def resolve_auto(cfg: NodeConfig, cpus: int | None = None) -> tuple[bool, int, str]:
    """(cameras in the worker, callback-thread priority, why) with "auto" / -1 decided by the
    CPUs the process may use; explicit values are kept as given."""
    cpus = usable_cpus() if cpus is None else cpus
    many = cpus >= AUTO_MIN_CPUS
    cams = many if cfg.cameras_in_worker == "auto" else cfg.cameras_in_worker == "true"
    prio = (AUTO_EXECUTOR_PRIORITY if many else 0) if cfg.executor_priority < 0 else cfg.executor_priority
    if cfg.control_priority and prio >= cfg.control_priority:
        prio = max(0, cfg.control_priority - 1)
    auto = [n for n, a in (("cameras_in_worker", cfg.cameras_in_worker == "auto"),
                           ("executor_priority", cfg.executor_priority < 0)) if a]
    why = (f"{', '.join(auto)} auto: {cpus} usable CPUs, {'>=' if many else '<'} {AUTO_MIN_CPUS}: "
           f"cameras_in_worker={str(cams).lower()}, executor_priority={prio}") if auto else ""
    return cams, prio, why

