"""Which arm does a checkpoint move at each episode's first frame, compared with the expert?

`python -m xr1_policy_node.train.choice_probe --checkpoint DIR --cache DIR [--val-episodes 8]`
`python -m xr1_policy_node.train.choice_probe --checkpoint DIR --data BAGS...`

`--cache` probes the training run's own episodes (its last `--val-episodes` are held out);
`--data` probes bags recorded with `data record --max-frames 1` from seeds training never
saw, all of them held out.

At an episode's first frame the robot stands at home, so its state says nothing about which
cube to take: only the instruction and the images do. Later frames give it away (the arm
that has started moving), which is why a policy can fit the data well and still not read the
instruction. This probe integrates the flow from zero noise (as the node serves xr1-small)
at every first frame of a dataset cache and counts how often the arm that moves most agrees
with the expert's, per instruction colour and expert arm.

It also says whether the first chunk heads for the cube: where the expert's arm is at the
chunk's end (its last EE position delta), against the expert's own chunk. A policy that ignores
where the cube is and reaches for where cubes lie on average scores no better than that mean
(the "blind" figure), and explains none of the spread (R^2 0).

With bags recorded with `--all-targets` (each scene once per cube), it says whether the first
chunk heads for the named cube rather than the other one: its chunk-end EE deltas (both arms)
are nearer the expert's for the named cube than the expert's for the other cube of the same
scene. Split by whether the two cubes are on one side (the same expert arm for either), where
the arm alone does not tell the cubes apart.
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from xr1_policy_node.recording.demo_format import scene_of


def ee_position_slices(robot_yaml=None) -> dict[str, slice]:
    """Arm -> slice of its EE position delta in the action vector, from the robot's layout."""
    from xr1_policy_node.data.reader import DEFAULT_ROBOT
    from xr1_policy_node.kinematics import RobotDescription

    layout = RobotDescription.load(robot_yaml or DEFAULT_ROBOT).action_layout
    return {e.arm: e.slice for e in layout.entries if e.kind == "ee_delta_pos"}


def moving_arm(actions: np.ndarray, ee_pos: dict[str, slice]) -> str:
    """'left' or 'right': the arm whose EE deltas over the chunk (H, D) are larger."""
    a = np.asarray(actions)
    moved = {arm: np.abs(a[:, sl]).sum() for arm, sl in ee_pos.items()}
    return "left" if moved["left"] > moved["right"] else "right"


def reach_figures(arms: list[str], predicted: np.ndarray, expert: np.ndarray) -> dict:
    """Per expert arm: median distance (mm) of the predicted chunk-end EE delta (N, 3) from the
    expert's, the same for the arm's mean expert delta (blind to the cube), and the R^2 of the
    prediction over the expert deltas' spread."""
    arms, predicted, expert = np.asarray(arms), np.asarray(predicted), np.asarray(expert)
    out = {}
    for arm in sorted(set(arms.tolist())):
        p, e = predicted[arms == arm], expert[arms == arm]
        spread = ((e - e.mean(0)) ** 2).sum()
        out[arm] = {"n": int(len(e)),
                    "error_mm": 1e3 * float(np.median(np.linalg.norm(p - e, axis=1))),
                    "blind_error_mm": 1e3 * float(np.median(np.linalg.norm(e - e.mean(0), axis=1))),
                    "r2": float(1 - ((p - e) ** 2).sum() / spread) if spread > 0 else float("nan")}
    return out


def cube_figures(rows: list) -> dict[str, tuple[int, int]]:
    """rows: (scene, colour, expert arm, predicted (k,), expert (k,)) chunk-end EE deltas per
    first frame. For each scene recorded once per colour: is the prediction for a colour nearer
    that colour's expert chunk than the other colour's? -> {"one side" | "both sides":
    (nearer the named cube, frames)}."""
    by_scene: dict[str, dict] = {}
    for scene, colour, arm, pred, expert in rows:
        by_scene.setdefault(scene, {})[colour] = (arm, np.asarray(pred), np.asarray(expert))
    out = {"one side": [0, 0], "both sides": [0, 0]}
    for pair in by_scene.values():
        if len(pair) != 2:
            continue
        (arm_a, pred_a, exp_a), (arm_b, pred_b, exp_b) = pair.values()
        side = out["one side" if arm_a == arm_b else "both sides"]
        for pred, own, other in ((pred_a, exp_a, exp_b), (pred_b, exp_b, exp_a)):
            side[0] += int(np.linalg.norm(pred - own) < np.linalg.norm(pred - other))
            side[1] += 1
    return {k: (v[0], v[1]) for k, v in out.items()}


def probe(checkpoint: str, cache: str | None, val_episodes: int = 8, head: str = "flow",
          data: list[str] | None = None, reach: list | None = None,
          cubes: list | None = None) -> Counter:
    """Counts of (split, colour, expert arm, agrees); with a list `reach`, appends (expert arm,
    agrees, predicted and expert chunk-end EE delta of that arm) for every first frame to it;
    with a list `cubes`, the rows `cube_figures` takes (both arms' deltas)."""
    import torch

    from xr1_policy_node.data.dataset import load_cache
    from xr1_policy_node.data.view_questions import named_colour
    from xr1_policy_node.model.checkpoint import load_checkpoint
    from xr1_policy_node.model.choice import ChoiceHead
    from xr1_policy_node.model.observation import Observation
    from xr1_policy_node.model.prompt import Preprocessor
    from xr1_policy_node.model.train import TrainBatch, Trainer

    torch.set_num_threads(1)
    model, norm, tokenizer = load_checkpoint(checkpoint)
    if data:
        from xr1_policy_node.data.dataset import arrays_from_bags
        from xr1_policy_node.data.reader import ReaderOptions

        # first-frame bags: one sample each, and no episode got to "placed"
        data, _ = arrays_from_bags(data, model.cfg, ReaderOptions(require_success=False,
                                                                  min_samples=1))
        val_episodes = len(data.instructions)
    else:
        data, _ = load_cache(cache)
    model.eval()
    trainer = Trainer(model, Preprocessor(model.cfg, tokenizer), norm)
    ee_pos = ee_position_slices()
    both = np.r_[ee_pos["left"], ee_pos["right"]]  # both arms' EE position deltas
    n = len(data.instructions)
    counts: Counter = Counter()
    for ep in range(n):
        i = int(np.flatnonzero(data.episode == ep)[0])
        obs = Observation({c: data.images[c][i] for c in data.images}, data.states[i])
        inputs, state, _, _ = trainer._inputs(TrainBatch([obs], [data.instructions[ep]],
                                                         data.actions[i:i + 1], None))
        noise = torch.zeros(1, model.cfg.chunk_size, model.cfg.action_dim)
        with torch.inference_mode():
            if head == "choice":  # the Choice Policy head's best-scored candidate
                prefix = model.encode_prefix(inputs, state)
                pred = ChoiceHead.select(prefix.candidates, prefix.scores).float()
            else:
                pred, _ = model.sample(inputs, state, noise)
        expert = moving_arm(data.actions[i], ee_pos)
        split = "val" if ep >= n - val_episodes else "train"
        colour = named_colour(data.instructions[ep]) or "?"
        chunk = norm.denormalise_actions(pred.numpy())[0]
        agree = moving_arm(chunk, ee_pos) == expert
        counts[(split, colour, expert, agree)] += 1
        if reach is not None:
            reach.append((expert, agree, chunk[-1, ee_pos[expert]],
                          np.asarray(data.actions[i])[-1, ee_pos[expert]]))
        if cubes is not None:
            cubes.append((scene_of(data.sources[ep]), colour, expert, chunk[-1, both],
                          np.asarray(data.actions[i])[-1, both]))
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--cache", help="dataset cache of the training run")
    src.add_argument("--data", nargs="+", help="first-frame bags from unseen seeds")
    ap.add_argument("--val-episodes", type=int, default=8, help="as in the training run")
    ap.add_argument("--head", choices=("flow", "choice"), default="flow",
                    help="flow: from zero noise, as xr1-small is served")
    args = ap.parse_args(argv)
    reach: list = []
    cubes: list = []
    counts = probe(args.checkpoint, args.cache, args.val_episodes, args.head, args.data, reach,
                   cubes)
    for split in ("train", "val"):
        rows = {k[1:]: v for k, v in counts.items() if k[0] == split}
        if not rows:
            continue
        total = sum(rows.values())
        agree = sum(v for k, v in rows.items() if k[2])
        print(f"{split}: first-frame arm agrees with the expert in {agree}/{total}")
        for colour, arm in sorted({k[:2] for k in rows}):
            ok, bad = rows.get((colour, arm, True), 0), rows.get((colour, arm, False), 0)
            print(f"  {colour:5s} cube, expert uses the {arm:5s} arm: {ok}/{ok + bad}")
    # where the arm is right: a wrong arm's small deltas would count as a short reach
    agreed = [r for r in reach if r[1]]
    print("the first chunk's end, where the arm agrees:" + ("" if agreed else " no such frame"))
    arms, _, pred, expert = zip(*agreed, strict=True) if agreed else ((), (), (), ())
    for arm, f in reach_figures(list(arms), np.array(pred), np.array(expert)).items():
        print(f"  {arm:5s} arm, {f['n']} frames: {f['error_mm']:.0f} mm from the expert's "
              f"(blind to the cube: {f['blind_error_mm']:.0f} mm), R^2 {f['r2']:.2f}")
    for side, (nearer, n) in cube_figures(cubes).items():
        if n:  # only bags recorded with --all-targets pair up
            print(f"scenes with the cubes on {side}: the first chunk is nearer the expert's "
                  f"for the named cube than for the other in {nearer}/{n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
