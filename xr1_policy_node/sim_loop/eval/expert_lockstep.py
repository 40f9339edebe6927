"""Lock step, the expert through the node: the bridge's --expert chunks into the node's executor
runtime, stepped with the MuJoCo sim on one clock, no ROS; and the base path measured.

`python -m xr1_policy_node.eval.expert_lockstep --sim-config config/sim_whole.yaml --seeds 0:40`

What split mode runs over DDS (tests/node/test_node_sim.py's split-mode test), on sim time:
every `expert_replan_steps` chunk steps the sim config's expert (HandoverExpert for `task:
handover`) plans a chunk from the measured state, and the node's Controller (role executor:
ChunkIntake, IK in the worker, ChunkScheduler, MotionStage with the base smoother, the safety
guard) executes it; each control period its command goes into the sim as the bridge takes
/joint_trajectory_controller/joint_trajectory and /cmd_vel. The worker answers `latency` s of
sim time after the chunk arrived (runtime.InlineWorker, IK only).

The base path, per episode: the commanded twist (the node's /cmd_vel) against the base's
measured velocity in the base frame (what /odom reports): the lag that best aligns them and the
RMS tracking error at that lag and at none; the commanded twist's jerk at the chunk splices
(the largest |d2v/dt2| within 3 ticks of each splice, mean over splices) and over the episode;
the peak commanded speed, acceleration and yaw rate against robot.yaml's limits.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from xr1_policy_node.sim_loop.eval.lockstep import joint_limits, submit_command, write_outcomes
from xr1_policy_node.sim_loop.eval.run import parse_seeds

WHOLE_MILESTONES = ("arrived", "reached", "grasped", "both_held", "handed_over", "placed")


@dataclass(frozen=True)
class ExpertLockstepOptions:
    sim_config: str = "config/sim_whole.yaml"
    node_config: str = "config/node.yaml"
    seeds: tuple[int, ...] = tuple(range(40))
    latency_s: float = 0.03  # sim s from a chunk's arrival to its IK answer
    episode_s: float = 60.0  # sim s before an episode counts as failed
    settle_s: float = 0.3  # sim s run on after success


@dataclass
class BasePath:
    """The base's commanded twist against its measured one (base frame), one episode."""

    lag_s: float = math.nan  # shift of the measured twist that best matches the command
    track_rms: float = math.nan  # m/s, |v_measured - v_commanded| RMS (linear), at no shift
    track_rms_at_lag: float = math.nan  # m/s, the same after shifting by lag_s
    yaw_track_rms: float = math.nan  # rad/s, at no shift
    peak_speed: float = 0.0  # m/s, largest commanded |vx|, |vy|
    peak_yaw_rate: float = 0.0  # rad/s
    peak_accel: float = 0.0  # m/s^2, largest commanded change of vx or vy per tick / dt
    jerk_rms: float = math.nan  # m/s^3, commanded linear twist, the episode
    jerk_at_splice: float = math.nan  # m/s^3, mean of the largest |jerk| near each splice
    drive_s: float = math.nan  # s from the instruction to `arrived`


@dataclass
class ExpertOutcome:
    seed: int
    target: str
    side: str
    success: bool
    milestones: dict[str, bool]
    sim_time: float  # s from the reset to success (or to the time limit)
    chunks: int
    phase: str  # the expert's phase at the end
    faults: tuple[str, ...]
    base: BasePath = field(default_factory=BasePath)
    keep_out_stops: int = 0


def base_path_figures(cmd: np.ndarray, meas: np.ndarray, splices: list[int],
                      dt: float, max_lag_ticks: int = 50) -> BasePath:
    """cmd, meas: (T, 3) vx, vy, wz per control tick (base frame); splices: tick indices."""
    out = BasePath()
    if len(cmd) < 8:
        return out
    moving = np.abs(cmd[:, :2]).max() > 1e-4
    lin_c, lin_m = cmd[:, :2], meas[:, :2]
    out.track_rms = float(np.sqrt(np.mean(np.sum((lin_m - lin_c) ** 2, axis=1))))
    out.yaw_track_rms = float(np.sqrt(np.mean((meas[:, 2] - cmd[:, 2]) ** 2)))
    if moving:
        errs = [np.mean(np.sum((lin_m[k:] - lin_c[:len(lin_c) - k]) ** 2, axis=1))
                for k in range(min(max_lag_ticks, len(cmd) - 2))]
        k = int(np.argmin(errs))
        out.lag_s, out.track_rms_at_lag = k * dt, float(np.sqrt(errs[k]))
    out.peak_speed = float(np.abs(lin_c).max())
    out.peak_yaw_rate = float(np.abs(cmd[:, 2]).max())
    out.peak_accel = float(np.abs(np.diff(lin_c, axis=0)).max() / dt)
    jerk = np.abs(np.diff(lin_c, n=2, axis=0)).max(axis=1) / dt ** 2
    out.jerk_rms = float(np.sqrt(np.mean(jerk ** 2)))
    peaks = [jerk[max(0, s - 3):s + 1].max() for s in splices if 0 < s < len(jerk)]
    out.jerk_at_splice = float(np.mean(peaks)) if peaks else math.nan
    return out


def evaluate(opt: ExpertLockstepOptions, progress=print) -> list[ExpertOutcome]:
    from sim_bridge.config import SimConfig
    from sim_bridge.expert import ScriptedExpert
    from sim_bridge.expert_handover import HandoverExpert
    from sim_bridge.sim import SimCore
    from xr1_msgs_py.params import load_params
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.paths import resolve_path
    from xr1_policy_node.runtime.config import NodeConfig
    from xr1_policy_node.runtime.controller import Controller
    from xr1_policy_node.runtime.inline_worker import InlineWorker
    from xr1_policy_node.runtime.jobs import PolicySpec
    from xr1_policy_node.runtime.motion import MotionStage
    from xr1_policy_node.runtime.supervisor import WorkerSupervisor

    sim_cfg = load_params(resolve_path(opt.sim_config), "sim_bridge", SimConfig)
    sim_cfg = replace(sim_cfg, cameras_enabled=False)
    node_cfg = load_params(resolve_path(opt.node_config), "xr1_policy_node", NodeConfig)
    node_cfg = replace(node_cfg, role="executor", worker="thread")
    desc_path = str(resolve_path(node_cfg.robot_description))
    desc = RobotDescription.load(desc_path)
    sim = SimCore(sim_cfg)
    expert = (HandoverExpert if sim_cfg.task == "handover" else ScriptedExpert)(sim)
    spec = PolicySpec(robot_description=desc_path, solve_only=True, device="cpu")
    clock = [0.0]
    worker = InlineWorker(spec, lambda: clock[0], opt.latency_s)
    outcomes = []
    for seed in opt.seeds:
        worker.close()
        sup = WorkerSupervisor(lambda: worker, node_cfg.inference_timeout_s, 120.0)
        ctl = Controller(node_cfg, MotionStage(desc, node_cfg.control_dt), sup,
                         layout_version=str(expert.codec.layout.version))
        o = run_episode(sim, expert, ctl, clock, seed, opt, desc)
        outcomes.append(o)
        b = o.base
        progress(f"[expert lockstep] seed {seed:3d} {o.target:5s} {o.side:5s} "
                 f"{'SUCCESS' if o.success else 'fail   '} {o.sim_time:5.1f} s  "
                 f"milestones {[m for m in WHOLE_MILESTONES if o.milestones.get(m)]}  "
                 f"phase {o.phase}  chunks {o.chunks}  base lag {b.lag_s:.2f} s  track "
                 f"{b.track_rms:.3f} ({b.track_rms_at_lag:.3f} at lag) m/s  jerk splice "
                 f"{b.jerk_at_splice:.1f} rms {b.jerk_rms:.1f} m/s^3  faults {list(o.faults)}")
    return outcomes


def run_episode(sim, expert, ctl, clock, seed: int, opt: ExpertLockstepOptions,
                desc) -> ExpertOutcome:
    """One episode: the bridge's expert -> Controller (executor) -> sim, one clock."""
    from xr1_policy_node.runtime.chunk import Chunk

    spec = sim.reset(seed=seed)
    expert.reset()
    names = list(sim.index.position_joints)
    pidx = desc.indices(tuple(names))
    limits = joint_limits(desc, names)
    base_cols = sim.index.base_cols
    t0 = sim.time
    clock[0] = t0
    ctl.tick(t0)
    ctl.on_instruction(spec.instruction.encode(), t0)
    period = sim.cfg.expert_replan_steps * sim.cfg.expert_chunk_dt
    next_chunk, chunk_id, success_at, arrived_at = t0, 0, None, None
    cmd_tw, meas_tw, splices, last_chunk = [], [], [], 0
    m = sim.task.milestones
    while sim.time - t0 < opt.episode_s:
        t = clock[0] = sim.time
        q = sim.joint_positions()
        ctl.on_joint_state(q, t, t)
        if t + 1e-9 >= next_chunk and expert.phase() != "done":
            ch = expert.chunk(30, sim.cfg.expert_chunk_dt)
            chunk_id += 1
            ctl.on_chunk(Chunk(chunk_id, ctl.episode.id, ch.stamp, ch.step_dt, ch.actions,
                               ch.reference_q, source="scripted_expert", inference_latency=0.0,
                               layout_version=str(expert.codec.layout.version)), t)
            next_chunk += period
        cmd = ctl.tick(t)
        if cmd is not None:
            submit_command(sim, cmd, t, ctl.cfg, names, pidx, limits)
            cmd_tw.append(np.asarray(cmd.base_twist, dtype=float))
            v = sim.data.qvel[sim.index.dof_adr[base_cols]]
            yaw = float(q[base_cols[2]])
            c, s = math.cos(yaw), math.sin(yaw)
            meas_tw.append(np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]]))
            cid = ctl.scheduler.chunk.chunk_id if ctl.scheduler.chunk is not None else 0
            if cid != last_chunk:
                splices.append(len(cmd_tw) - 1)
                last_chunk = cid
        m = sim.step_control()
        if arrived_at is None and getattr(m, "arrived", False):
            arrived_at = sim.time
        if success_at is None and m.placed:
            success_at = sim.time
        if success_at is not None and sim.time - success_at >= opt.settle_s:
            break
    # measured velocity of tick k is the result of command k: align by one tick
    meas = np.array(meas_tw[1:] + [meas_tw[-1]]) if meas_tw else np.zeros((0, 3))
    bp = base_path_figures(np.array(cmd_tw), meas, splices[1:], sim.control_dt)
    bp.drive_s = (arrived_at - t0) if arrived_at is not None else math.nan
    ms = {k: bool(getattr(m, k, False)) for k in WHOLE_MILESTONES}
    return ExpertOutcome(
        seed, spec.target, getattr(spec, "side", ""), success_at is not None, ms,
        (success_at if success_at is not None else sim.time) - t0, len(splices),
        expert.phase(), tuple(ctl.faults(sim.time)), bp,
        sim.keep_out.stops if sim.keep_out is not None else 0)


def summary(outcomes: list[ExpertOutcome], robot_limits: tuple[float, float, float]) -> str:
    """Markdown: success, time to success, how many episodes reached each milestone, the
    failures' last phase, and the base path (median and worst over the episodes)."""
    if not outcomes:
        return "no episodes"
    ok = [o for o in outcomes if o.success]
    failed = [o for o in outcomes if not o.success]
    lines = ["| episodes | success | mean s to success | " + " | ".join(WHOLE_MILESTONES)
             + " | failures' last phase |",
             "|---|---|---|" + "---|" * len(WHOLE_MILESTONES) + "---|"]
    t = f"{np.mean([o.sim_time for o in ok]):.1f}" if ok else "-"
    marks = " | ".join(str(sum(o.milestones[k] for o in outcomes)) for k in WHOLE_MILESTONES)
    last = ", ".join(f"{o.seed}: {o.phase}" for o in failed) or "-"
    lines.append(f"| {len(outcomes)} | {len(ok)} / {len(outcomes)} | {t} | {marks} | {last} |")
    figs = [("lag s", "lag_s"), ("tracking RMS m/s", "track_rms"),
            ("tracking RMS at lag m/s", "track_rms_at_lag"), ("yaw tracking RMS rad/s",
                                                             "yaw_track_rms"),
            ("jerk at splices m/s^3", "jerk_at_splice"), ("jerk RMS m/s^3", "jerk_rms"),
            ("peak speed m/s", "peak_speed"), ("peak yaw rate rad/s", "peak_yaw_rate"),
            ("peak accel m/s^2", "peak_accel"), ("drive s (to arrived)", "drive_s")]
    lines += ["", "| base path | median | worst |", "|---|---|---|"]
    for label, key in figs:
        vals = np.array([getattr(o.base, key) for o in outcomes], dtype=float)
        vals = vals[np.isfinite(vals)]  # NaN: not measured (a task whose base never drives)
        lines.append(f"| {label} | {np.median(vals):.3f} | {vals.max():.3f} |" if len(vals)
                     else f"| {label} | - | - |")
    lines.append(f"| robot.yaml base_vel | {robot_limits} | |")
    lines.append(f"| keep-out stops | {sum(o.keep_out_stops for o in outcomes)} | |")
    return "\n".join(lines)


def _base_limits() -> tuple[float, ...]:
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.paths import resolve_path

    desc = RobotDescription.load(str(resolve_path("config/robots/xr1_bimanual/robot.yaml")))
    return tuple(float(v) for v in desc.safety.base_vel)


def load_outcomes(paths: list[str]) -> list[ExpertOutcome]:
    """The outcomes of --out files, in the order given."""
    out = []
    for path in paths:
        for o in json.loads(Path(path).read_text())["outcomes"]:
            o = dict(o, base=BasePath(**o["base"]), faults=tuple(o["faults"]))
            out.append(ExpertOutcome(**o))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.eval.expert_lockstep",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--sim-config", default=ExpertLockstepOptions.sim_config)
    p.add_argument("--node-config", default=ExpertLockstepOptions.node_config)
    p.add_argument("--seeds", default="0:40", help="A:B or a,b,c")
    p.add_argument("--latency", type=float, default=ExpertLockstepOptions.latency_s)
    p.add_argument("--episode-s", type=float, default=ExpertLockstepOptions.episode_s)
    p.add_argument("--out", default="", help="write the outcomes as JSON here")
    p.add_argument("--merge", nargs="+", metavar="JSON",
                   help="run nothing: the summary of the outcomes in these --out files")
    a = p.parse_args(argv)
    if a.merge:
        print(summary(load_outcomes(a.merge), _base_limits()))
        return 0
    opt = ExpertLockstepOptions(a.sim_config, a.node_config, parse_seeds(a.seeds), a.latency,
                                a.episode_s)
    outcomes = evaluate(opt)
    print(summary(outcomes, _base_limits()))
    if a.out:
        write_outcomes(a.out, opt, outcomes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
