"""Lock-step evaluation: the node's runtime stepped with the MuJoCo sim on one clock, no ROS.

`python -m xr1_policy_node.eval.lockstep --checkpoint DIR --seeds 0:20 [--latency 0.1]
[--set max_prefix_steps=0] [--noise 0]`

The Controller, MotionStage, policy and IK are the node's own; the sim is the bridge's SimCore
and camera renderer. Each control period: joint state in, a camera frame every 1/camera_rate
s, one tick, the command into the sim as the bridge would take it, one physics period. The
worker answers a request `latency` s of sim time after it went out (runtime.InlineWorker),
whatever the computation took here, so the committed prefix, the splice and the degradation
see the latency of the machine being modelled, and a seed's run is the same on any machine.

What it leaves out against `python -m xr1_policy_node.eval` (the figures to report): DDS, the
bridge's render thread and pacing, the worker process, this machine's own latency. It is the
tool for comparing settings side by side (prefix on/off, noise 1/0) on equal terms.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from xr1_msgs_py.command import command_knots
from xr1_policy_node.runtime.config import NodeConfig, config_changes
from xr1_policy_node.sim_loop.eval.run import MILESTONES, parse_seeds


@dataclass(frozen=True)
class LockstepOptions:
    checkpoint: str
    sim_config: str = "config/sim.yaml"
    node_config: str = "config/node.yaml"
    seeds: tuple[int, ...] = tuple(range(20))
    latency_s: float = 0.1  # sim s from request to answer (the modelled machine's inference)
    episode_s: float = 25.0  # sim s before an episode counts as failed
    settle_s: float = 0.3  # sim s run on after success
    noise_scale: float | None = None  # None: the checkpoint's
    phrasings: str = ""  # "": the sim config's
    node_changes: tuple[tuple[str, object], ...] = ()  # NodeConfig fields to override


@dataclass
class LockstepOutcome:
    seed: int
    target: str
    instruction: str
    success: bool
    milestones: dict[str, bool]
    sim_time: float  # s from the instruction to success (or to the time limit)
    chunks: int  # chunks the executor took
    jerk_rms: float  # rad/s^3 over the commanded arm joints, the whole episode
    jerk_at_splice: float  # rad/s^3, mean of the largest |jerk| within 3 ticks of each splice
    faults: tuple[str, ...]
    # committed actions handed to the model with each request after the first (the clean prefix)
    prefix_steps: tuple[int, ...] = ()
    closest_mm: float = float("nan")  # the nearest either EE came to the target cube
    expert_arm: str = ""  # the arm the experts use: the one on the target cube's side
    moved_arm: str = ""  # the arm whose EE travelled farther (the one the policy chose)
    # the nearest either EE came to the other cube: a failure that came nearer it than the
    # target went for the wrong cube, not short of the right one
    other_closest_mm: float = float("nan")


def jerk_figures(positions: np.ndarray, splices: list[int], dt: float) -> tuple[float, float]:
    """(RMS jerk, mean peak jerk around the chunk splices) of commanded positions (T, n)."""
    if len(positions) < 4:
        return float("nan"), float("nan")
    jerk = np.abs(np.diff(positions, n=3, axis=0)) / dt ** 3  # row i: ticks i..i+3
    per_tick = jerk.max(axis=1)
    peaks = [per_tick[max(0, k - 3):k + 1].max() for k in splices if 0 < k < len(per_tick)]
    rms = float(np.sqrt(np.mean(jerk ** 2)))
    return rms, float(np.mean(peaks)) if peaks else float("nan")


@contextmanager
def checkpoint_with_noise(ckpt: str, noise_scale: float | None):
    """The checkpoint itself, or a temporary copy whose config.json sets noise_scale."""
    if noise_scale is None:
        yield ckpt
        return
    with tempfile.TemporaryDirectory(prefix="xr1-noise-") as tmp:
        out = Path(tmp) / Path(ckpt).name
        out.mkdir()
        for f in Path(ckpt).iterdir():
            if f.name != "config.json" and f.is_file():
                (out / f.name).symlink_to(f.resolve())
        meta = json.loads((Path(ckpt) / "config.json").read_text())
        meta["config"]["noise_scale"] = float(noise_scale)
        (out / "config.json").write_text(json.dumps(meta, indent=1))
        yield str(out)


def evaluate(opt: LockstepOptions, progress=print) -> list[LockstepOutcome]:
    from sim_bridge.config import SimConfig
    from sim_bridge.render import CameraRenderer
    from sim_bridge.sim import SimCore
    from xr1_msgs_py.params import load_params
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.kinematics.names import CAMERAS
    from xr1_policy_node.paths import resolve_path
    from xr1_policy_node.runtime.controller import Controller
    from xr1_policy_node.runtime.inline_worker import InlineWorker
    from xr1_policy_node.runtime.jobs import PolicySpec
    from xr1_policy_node.runtime.motion import MotionStage
    from xr1_policy_node.runtime.supervisor import WorkerSupervisor

    sim_cfg = load_params(resolve_path(opt.sim_config), "sim_bridge", SimConfig)
    if opt.phrasings:
        sim_cfg = replace(sim_cfg, phrasings=opt.phrasings)
    node_cfg = load_params(resolve_path(opt.node_config), "xr1_policy_node", NodeConfig)
    node_cfg = replace(node_cfg, worker="thread", image_width=sim_cfg.camera_width,
                       image_height=sim_cfg.camera_height, **dict(opt.node_changes))
    desc_path = str(resolve_path(node_cfg.robot_description))
    desc = RobotDescription.load(desc_path)
    sim = SimCore(sim_cfg)  # starts at episode 0, as the bridge: seed k's scene matches eval's
    if tuple(sim.index.joint_order) != tuple(desc.joint_order):
        raise ValueError("sim and robot description disagree on the joint order")
    renderer = CameraRenderer(sim.model, sim_cfg.camera_width, sim_cfg.camera_height,
                              dict(CAMERAS), sim_cfg.camera_msaa_samples)
    names = list(sim.index.position_joints)
    pidx = desc.indices(tuple(names))
    limits = joint_limits(desc, names)
    outcomes = []
    with checkpoint_with_noise(opt.checkpoint, opt.noise_scale) as ckpt:
        spec = PolicySpec(robot_description=desc_path, checkpoint=ckpt,
                          torch_threads=node_cfg.torch_threads, device="cpu")
        clock = [0.0]
        worker = InlineWorker(spec, lambda: clock[0], opt.latency_s)
        try:
            for seed in opt.seeds:
                worker.close()  # an answer of the previous episode is void
                worker.reseed(seed)  # its noise is the seed's own, whichever episodes ran before
                sup = WorkerSupervisor(lambda: worker, node_cfg.inference_timeout_s, 120.0)
                ctl = Controller(replace(node_cfg, checkpoint=ckpt),
                                 MotionStage(desc, node_cfg.control_dt), sup)
                worker.submitted.clear()  # this episode's requests only (they hold images)
                o = _episode(sim, renderer, ctl, clock, seed, opt, names, pidx, limits,
                             sim_cfg.camera_rate_hz)
                o.prefix_steps = tuple(_prefix_len(r) for r in worker.submitted[1:])
                outcomes.append(o)
                progress(f"[lockstep] seed {seed:3d} {o.target:5s} "
                         f"{'SUCCESS' if o.success else 'fail   '} {o.sim_time:5.1f} s  "
                         f"milestones {[m for m in MILESTONES if o.milestones.get(m)]}  "
                         f"moved {o.moved_arm:5s} (expert {o.expert_arm:5s})  "
                         f"closest {o.closest_mm:.0f} mm (other cube {o.other_closest_mm:.0f})  chunks {o.chunks}  jerk rms {o.jerk_rms:.0f} splice {o.jerk_at_splice:.0f}  "
                         f"prefix {np.mean(o.prefix_steps) if o.prefix_steps else 0:.1f}")
        finally:
            renderer.close()
    return outcomes


def _prefix_len(req) -> int:
    actions = getattr(req, "prefix_actions", None)
    return 0 if actions is None else len(actions)


def joint_limits(desc, names) -> tuple[np.ndarray, np.ndarray]:
    lim = desc.limits.select(names)
    return np.asarray(lim.lower), np.asarray(lim.upper)


def submit_command(sim, cmd, t: float, cfg: NodeConfig, names, pidx, limits) -> None:
    """A tick's command to the sim as the node publishes it: the position joints' trajectory
    from t (command_knots: the command's point and its rest point) and the base twist."""
    from sim_bridge.commands import TrajectoryPoint

    knots = command_knots(cmd.positions[pidx], cmd.velocities[pidx], cfg.command_lead_s,
                          cfg.command_brake_s, *limits)
    sim.submit_trajectory(names, [TrajectoryPoint(list(p), list(v), (), tf)
                                  for p, v, tf in knots], start_time=t)
    sim.submit_twist(*(float(v) for v in cmd.base_twist))


def _episode(sim, renderer, ctl, clock, seed: int, opt: LockstepOptions, names, pidx, limits,
             camera_rate_hz: float) -> LockstepOutcome:
    from sim_bridge.expert import arm_for

    spec = sim.reset(seed=seed)
    t0 = sim.time
    clock[0] = t0
    ctl.tick(t0)
    ctl.on_instruction(spec.instruction.encode(), t0)
    next_frame, success_at = t0, None
    commanded, splices, last_chunk = [], [], 0
    m = sim.task.milestones
    ee_last, ee_path = sim.task.ee_positions(sim.data), np.zeros(2)
    others = [c for c in spec.cubes if c != spec.target]
    other_closest = math.inf
    while sim.time - t0 < opt.episode_s:
        t = clock[0] = sim.time
        ctl.on_joint_state(sim.joint_positions(), t, t)
        if t >= next_frame - 1e-9:
            for key, image in renderer.render(sim.snapshot()).items():
                ctl.on_image(key, image, t, t)
            next_frame += 1.0 / camera_rate_hz
        cmd = ctl.tick(t)
        if cmd is not None:
            submit_command(sim, cmd, t, ctl.cfg, names, pidx, limits)
            commanded.append(cmd.positions[pidx])
            chunk_id = ctl.scheduler.chunk.chunk_id if ctl.scheduler.chunk is not None else 0
            if chunk_id != last_chunk:
                splices.append(len(commanded) - 1)
                last_chunk = chunk_id
        m = sim.step_control()
        ee = sim.task.ee_positions(sim.data)
        ee_path += np.linalg.norm(ee - ee_last, axis=1)
        ee_last = ee
        for c in others:
            other_closest = min(other_closest, _nearest(ee, sim.task.cube_pose(sim.data, c)[0]))
        if success_at is None and m.placed:
            success_at = sim.time
        if success_at is not None and sim.time - success_at >= opt.settle_s:
            break
    rms, at_splice = jerk_figures(np.array(commanded), splices[1:], sim.control_dt)
    return LockstepOutcome(
        seed, spec.target, spec.instruction, success_at is not None,
        {k: bool(getattr(m, k)) for k in MILESTONES},
        (success_at if success_at is not None else sim.time) - t0, len(splices), rms, at_splice,
        tuple(ctl.faults(sim.time)), closest_mm=1e3 * m.closest_reach,
        expert_arm=arm_for(spec.cubes[spec.target].y),  # the base starts at the world origin
        moved_arm=("left", "right")[int(np.argmax(ee_path))],
        other_closest_mm=1e3 * other_closest)


def _nearest(ee: np.ndarray, point: np.ndarray) -> float:
    """Distance from the nearer of the (2, 3) EE positions to a point, m."""
    return float(np.min(np.linalg.norm(ee - point, axis=1)))


def summary_table(rows: dict[str, list[LockstepOutcome]]) -> str:
    """Markdown: one line per setting (success, mean time to success, jerk, how near the
    failures came to the target cube)."""
    out = ["| setting | success | mean s to success | jerk rms | jerk at splices | mean prefix | "
           "failures' closest mm (median) | failures on the expert's arm | "
           "failures nearer the other cube | "
           + " | ".join(MILESTONES) + " |",
           "|---|---|---|---|---|---|---|---|---|" + "---|" * len(MILESTONES)]
    for name, oc in rows.items():
        ok = [o for o in oc if o.success]
        t = f"{np.mean([o.sim_time for o in ok]):.1f}" if ok else "-"
        failed = [o for o in oc if not o.success]
        near = f"{np.median([o.closest_mm for o in failed]):.0f}" if failed else "-"
        on_arm = f"{sum(o.moved_arm == o.expert_arm for o in failed)} / {len(failed)}"
        wrong = f"{sum(o.other_closest_mm < o.closest_mm for o in failed)} / {len(failed)}"
        marks = " | ".join(str(sum(o.milestones[k] for o in oc)) for k in MILESTONES)
        out.append(f"| {name} | {len(ok)} / {len(oc)} | {t} | "
                   f"{np.nanmean([o.jerk_rms for o in oc]):.0f} | "
                   f"{np.nanmean([o.jerk_at_splice for o in oc]):.0f} | "
                   f"{np.mean([s for o in oc for s in o.prefix_steps] or [0]):.1f} | {near} | {on_arm} | {wrong} | {marks} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.eval.lockstep",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--sim-config", default=LockstepOptions.sim_config)
    p.add_argument("--node-config", default=LockstepOptions.node_config)
    p.add_argument("--seeds", default="0:20", help="A:B or a,b,c")
    p.add_argument("--latency", type=float, default=LockstepOptions.latency_s,
                   help="sim s from request to answer")
    p.add_argument("--episode-s", type=float, default=LockstepOptions.episode_s)
    p.add_argument("--noise", type=float, default=None, help="noise_scale (default: the checkpoint's)")
    p.add_argument("--phrasings", default="", choices=("", "canonical", "train", "heldout", "all"))
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a node config field, e.g. --set max_prefix_steps=0")
    p.add_argument("--out", default="", help="write the outcomes as JSON here")
    a = p.parse_args(argv)
    changes = config_changes(NodeConfig(), a.set)
    opt = LockstepOptions(a.checkpoint, a.sim_config, a.node_config, parse_seeds(a.seeds),
                          a.latency, a.episode_s, noise_scale=a.noise, phrasings=a.phrasings,
                          node_changes=tuple(changes.items()))
    outcomes = evaluate(opt)
    label = ", ".join([f"latency {a.latency:g} s"] + [f"{k}={v}" for k, v in changes.items()]
                      + ([f"noise {a.noise:g}"] if a.noise is not None else []))
    print(summary_table({label: outcomes}))
    if a.out:
        write_outcomes(a.out, opt, outcomes)
    return 0



def write_outcomes(path: str, opt, outcomes: list) -> None:
    """The run's options and outcomes (dataclasses) as JSON at `path`, its folder made."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps({"options": asdict(opt),
                                      "outcomes": [asdict(o) for o in outcomes]}, indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
