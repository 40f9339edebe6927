"""How much sampled flow noise moves a checkpoint's chunks, and whether finer integration helps.

`python -m xr1_policy_node.eval.flow_spread --checkpoint DIR [--sim-config F] [--seeds 0:3]
[--samples 12] [--steps 5,10,20] [--phases start,descend,lift,lower]`

For each seed's scene at each phase ("start": 0.5 s after the reset; a plan phase such as
"descend", "lift" or "lower": where the Markov expert, the demonstrations' own, has driven the
robot when that phase begins), rendered as the bridge does (the seeds' scenes are those of
`eval` and `eval.lockstep` with the same seed list), the chunk is sampled with noise_scale 1 under `--samples` noise seeds, for each number
of Euler steps (step size 1 / steps), and once with noise 0. Printed per row, in decoded action
units: the standard deviation over the samples (all steps of the chunk, its first 6, its last
6), how far the samples' mean lies from the noise-0 chunk, and how much each jitters from one
action to the next (`roughness`); `--per-entry` splits the spread
by action-layout entry (each arm's position, rotation, gripper, the base, ...). If the spread falls as the steps
grow, it is integration error; if it does not, the learned field carries the noise through.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace

import numpy as np

from xr1_policy_node.sim_loop.eval.run import parse_seeds


@dataclass(frozen=True)
class SpreadRow:
    seed: int
    phase: str
    steps: int
    std_all: float
    std_first6: float
    std_last6: float
    mean_vs_noise0: float
    noise0_abs: float
    # RMS over the chunk of the second difference between consecutive actions (per step^2),
    # mean over dimensions: a sampled chunk's jitter in time, against the noise-0 chunk's
    rough: float = 0.0
    rough_noise0: float = 0.0
    per_dim_std: tuple[float, ...] = ()  # per action dimension, over the whole chunk
    per_dim_noise0: tuple[float, ...] = ()  # the noise-0 chunk's mean |action| per dimension


def _scenes(sim_config: str, seeds, phases=("start",), settle_steps: int = 50):
    """(seed, phase, observation, instruction) of each seed's scene at each phase."""
    from sim_bridge.config import SimConfig
    from sim_bridge.expert_run import run_expert_episode
    from sim_bridge.render import CameraRenderer
    from sim_bridge.sim import SimCore
    from xr1_msgs_py.params import load_params
    from xr1_policy_node.kinematics import ChunkSolver, RobotDescription
    from xr1_policy_node.kinematics.codec import ActionCodec
    from xr1_policy_node.kinematics.names import CAMERAS, ROBOT_YAML
    from xr1_policy_node.model import Observation
    from xr1_policy_node.paths import resolve_path
    from xr1_policy_node.sim_loop.expert_markov import MarkovExpert

    cfg = load_params(resolve_path(sim_config), "sim_bridge", SimConfig)
    desc = RobotDescription.load(ROBOT_YAML)
    codec, solver = ActionCodec(desc), ChunkSolver(desc)
    for phase in phases:
        # A scene is drawn from (seed, episode number): a fresh sim per phase numbers the
        # seeds' episodes 1, 2, ... in every phase, as eval and eval.lockstep do.
        sim = SimCore(cfg)
        renderer = CameraRenderer(sim.model, cfg.camera_width, cfg.camera_height, dict(CAMERAS),
                                  cfg.camera_msaa_samples)
        expert = MarkovExpert(sim)
        try:
            for seed in seeds:
                spec = sim.reset(seed=seed)
                for _ in range(settle_steps):
                    sim.step_control()
                if phase != "start":
                    run_expert_episode(sim, expert, solver, stop_phase=phase)
                    if expert.phase() != phase:
                        raise ValueError(f"seed {seed}: the expert never reached {phase!r}")
                obs = Observation(images=renderer.render(sim.snapshot()),
                                  state=codec.state_vector(sim.joint_positions()))
                yield seed, phase, obs, spec.instruction
        finally:
            renderer.close()


def measure(policy, scenes, samples: int, steps_list) -> list[SpreadRow]:
    def configure(**kw) -> None:  # the model reads num_steps, step_dt and noise_scale per call
        policy.model.cfg = policy.cfg = replace(policy.cfg, **kw)

    served = policy.cfg
    rows = []
    try:
        for seed, phase, obs, instruction in scenes:
            for steps in steps_list:
                configure(num_steps=steps, step_dt=1.0 / steps, noise_scale=1.0)
                chunks = np.stack([policy.infer(obs, instruction, seed=s).actions
                                   for s in range(samples)])
                configure(noise_scale=0.0)
                noise0 = policy.infer(obs, instruction, seed=0).actions
                sd = chunks.std(axis=0)
                rows.append(SpreadRow(seed, phase, steps, float(sd.mean()), float(sd[:6].mean()),
                                      float(sd[-6:].mean()),
                                      float(np.abs(chunks.mean(axis=0) - noise0).mean()),
                                      float(np.abs(noise0).mean()),
                                      roughness(chunks), roughness(noise0[None]),
                                      tuple(sd.mean(axis=0).tolist()),
                                      tuple(np.abs(noise0).mean(axis=0).tolist())))
    finally:
        configure(num_steps=served.num_steps, step_dt=served.step_dt,
                  noise_scale=served.noise_scale)
    return rows


def roughness(chunks: np.ndarray) -> float:
    """(N, H, D) chunks -> RMS of a[t+1] - 2 a[t] + a[t-1] over samples, steps and dimensions
    that move: what jitters from one action to the next, not the motion itself."""
    d2 = np.diff(chunks, n=2, axis=1)
    moving = np.abs(chunks).max(axis=(0, 1)) > 0  # masked dimensions are zero throughout
    return float(np.sqrt((d2[..., moving] ** 2).mean())) if moving.any() else 0.0


def table(rows: list[SpreadRow]) -> str:
    out = ["| seed | phase | Euler steps | std, whole chunk | std, first 6 | std, last 6 | "
           "|mean - noise 0| | |noise-0 chunk| | roughness: noise 1 / noise 0 |",
           "|---|---|---|---|---|---|---|---|---|"]
    out += [f"| {r.seed} | {r.phase} | {r.steps} | {r.std_all:.4f} | {r.std_first6:.4f} | {r.std_last6:.4f} | "
            f"{r.mean_vs_noise0:.4f} | {r.noise0_abs:.4f} | {r.rough:.5f} / {r.rough_noise0:.5f} |"
            for r in rows]
    return "\n".join(out)


def per_entry_table(rows: list[SpreadRow], layout) -> str:
    """Spread / noise-0 size per action-layout entry (mean over its dimensions): which part of
    the action the noise moves most, against how much that part moves at all."""
    entries = [e for e in layout.entries if not e.masked]
    out = ["| seed | phase | steps | " + " | ".join(e.name for e in entries) + " |",
           "|---|---|---|" + "---|" * len(entries)]
    for r in rows:
        sd, mag = np.array(r.per_dim_std), np.array(r.per_dim_noise0)
        cells = [f"{sd[e.start:e.stop].mean():.4f} / {mag[e.start:e.stop].mean():.4f}"
                 for e in entries]
        out.append(f"| {r.seed} | {r.phase} | {r.steps} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.eval.flow_spread",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--sim-config", default="checkpoints/sim_small.yaml")
    p.add_argument("--seeds", default="0:3", help="A:B or a,b,c")
    p.add_argument("--samples", type=int, default=12, help="noise seeds per chunk (>= 2)")
    p.add_argument("--steps", default="5,10,20", help="Euler step counts, comma-separated")
    p.add_argument("--phases", default="start",
                   help="comma-separated: start and/or expert plan phases (approach, descend, "
                        "close, lift, carry, lower, open, ...)")
    p.add_argument("--per-entry", action="store_true",
                   help="also print spread / noise-0 size per action-layout entry")
    a = p.parse_args(argv)
    steps = [int(s) for s in a.steps.split(",") if s.strip()]
    if a.samples < 2 or not steps or min(steps) < 1:
        p.error("--samples must be >= 2 and --steps positive integers")
    from xr1_policy_node.model import Policy

    policy = Policy.from_checkpoint(a.checkpoint)
    phases = tuple(x.strip() for x in a.phases.split(",") if x.strip())
    rows = measure(policy, _scenes(a.sim_config, parse_seeds(a.seeds), phases), a.samples, steps)
    print(table(rows))
    if a.per_entry:
        from xr1_policy_node.kinematics import RobotDescription
        from xr1_policy_node.kinematics.names import ROBOT_YAML

        print()
        print(per_entry_table(rows, RobotDescription.load(ROBOT_YAML).action_layout))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
