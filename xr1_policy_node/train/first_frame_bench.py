"""A ten-minute test bench for the first-frame arm choice: train xr1-small from scratch on first
frames only, and probe the choice on training and unseen first frames as it learns.

`python -m xr1_policy_node.train.first_frame_bench --cache DIR --unseen BAGS --steps 1500`

At an episode's first frame only the instruction and the images say which arm to use (see
choice_probe.py), so first frames alone test whether a model reads them. `--readout flow`
trains the whole policy with its own loss (Trainer.train_step) and probes the flow's chunk from
zero noise; `--readout classify` trains only the VLM, with a linear head on the last prompt
token and a cross-entropy loss on the expert's arm: the VLM's part of the problem, without the
DiT. `--init-std`, `--vlm-width` and `--rope-theta` change the preset for one run.
Two probes split the VLM's problem (classify only): `--label red-in-left-wrist` asks whether the
left wrist view shows red pixels, which needs no word; `--blank VIEW ...` shows those views black.
`--aux red-in-left-wrist` trains a second head on that word-free target alongside the arm;
`--view-qa W` (flow) co-trains the policy's VLM on questions about its wrist views instead,
`--view-qa-where P` asking where a camera sees a cube in a share P of them, `--view-qa-target P`
where it sees the instruction's cube. With unseen bags
recorded with `--all-targets` (each scene once per cube), the flow readout also says whether
the first chunk heads for the named cube or the other one (choice_probe.cube_figures), split by
the cubes lying on one side or both.
Figures are printed every `--probe-every` steps (JSON lines), never asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace

import numpy as np


def bench_config(init_std: float = 0.0, vlm_width: int = 0, rope_theta: float = 0.0,
                 image_side: int = 0, view_qa: float = 0.0):
    """The xr1-small config with this run's changes (0: the preset's value)."""
    from .preset import IMAGE_SIDE, small_config

    cfg = small_config(image_side=image_side or IMAGE_SIDE)
    text, vision = dict(cfg.vlm["text_config"]), dict(cfg.vlm["vision_config"])
    dit = cfg.dit
    if vlm_width:
        text.update(hidden_size=vlm_width, head_dim=vlm_width // text["num_attention_heads"],
                    intermediate_size=2 * vlm_width)
        vision.update(hidden_size=vlm_width, intermediate_size=2 * vlm_width,
                      out_hidden_size=vlm_width)
        dit = replace(dit, hidden_size=vlm_width)  # the DiT's heads x the VLM's head_dim
    if init_std:
        text["initializer_range"] = vision["initializer_range"] = init_std
    if rope_theta:
        text["rope_parameters"] = dict(text["rope_parameters"], rope_theta=rope_theta)
    return cfg.replace(vlm={**cfg.vlm, "text_config": text, "vision_config": vision}, dit=dit,
                       view_qa_weight=view_qa or cfg.view_qa_weight)


class Bench:
    """One model, its trainer and the data; `train(steps)` yields a probe record every n."""

    def __init__(self, cfg, cache: str, unseen: list[str] | None, readout: str, seed: int = 0,
                 lr: float = 1e-3, batch_size: int = 16, probe_n: int = 200,
                 label: str = "arm", blank: tuple[str, ...] = (), aux: str = "",
                 where: float = 0.0, target: float = 0.0) -> None:
        import torch

        from xr1_policy_node.data.dataset import arrays_from_bags, load_cache, norm_stats
        from xr1_policy_node.data.reader import ReaderOptions
        from xr1_policy_node.model.modeling import XR1Model
        from xr1_policy_node.model.prompt import Preprocessor, load_tokenizer
        from xr1_policy_node.model.train import Trainer

        from .choice_probe import ee_position_slices

        if readout not in ("flow", "classify"):
            raise ValueError(f"readout must be flow or classify, got {readout!r}")
        if label not in LABELS or (label != "arm" and readout != "classify"):
            raise ValueError(f"label must be one of {LABELS} ({LABELS[1]}: classify only), "
                             f"got {label!r}")
        if aux not in ("", *LABELS[1:]) or (aux and readout != "classify"):
            raise ValueError(f"aux must be one of {LABELS[1:]} (classify only), got {aux!r}")
        if unknown := set(blank) - set(cfg.cameras):
            raise ValueError(f"unknown views to blank: {sorted(unknown)}; views: {cfg.cameras}")
        self.label, self.blank, self.aux = label, tuple(blank), aux
        self.where, self.target = where, target
        torch.set_num_threads(1)
        torch.manual_seed(seed)
        self.cfg, self.readout, self.lr, self.batch_size = cfg, readout, lr, batch_size
        self.probe_n = probe_n
        self.data, _ = load_cache(cache)
        if self.data.images[cfg.cameras[0]].shape[1:3] != _side(cfg):
            raise ValueError(f"the cache's views are {self.data.images[cfg.cameras[0]].shape[1:3]}, "
                             f"this config's {_side(cfg)}: build the cache at that size")
        self.unseen = (arrays_from_bags(unseen, cfg, ReaderOptions(require_success=False,
                                                                   min_samples=1))[0]
                       if unseen else None)
        episodes = np.arange(len(self.data.instructions))
        self.train_idx = self.data.subset(episodes)
        norm = norm_stats(self.data.states[self.train_idx], self.data.actions[self.train_idx])
        self.model = XR1Model(cfg)
        self.trainer = Trainer(self.model, Preprocessor(cfg, load_tokenizer()), norm, lr=lr,
                               seed=seed)
        self.ee_pos = ee_position_slices()
        self.both = np.r_[self.ee_pos["left"], self.ee_pos["right"]]  # both arms' EE deltas
        if readout == "classify":
            width = cfg.vlm["text_config"]["hidden_size"]
            self.head = torch.nn.Linear(width, 2)
            self.aux_head = torch.nn.Linear(width, 2)  # trained only with --aux
            self.params = [*self.model.model.parameters(), *self.head.parameters(),
                           *self.aux_head.parameters()]
            self.opt = torch.optim.AdamW(self.params, lr=lr, weight_decay=0.0)
        self.rng = np.random.default_rng(seed)

    # --- data -----------------------------------------------------------------------------
    def _batch(self, d, idx):
        from .loop import sample_batch

        qa = self.rng if self.cfg.view_qa_weight > 0 and d is self.data else None
        batch = sample_batch(d, idx, qa, self.where, self.target)
        for obs in batch.observations:
            for view in self.blank:
                obs.images[view] = np.zeros_like(obs.images[view])
        return batch

    def _left(self, d, idx, label: str = "") -> np.ndarray:
        """The target: the expert's arm is the left one (or, for the vision-only label, the
        left wrist view shows red)."""
        from xr1_policy_node.data.view_questions import colour_pixels

        from .choice_probe import moving_arm

        if (label or self.label) == "red-in-left-wrist":
            return np.array([colour_pixels(d.images["left_wrist"][i], "red") > 0 for i in idx])
        return np.array([moving_arm(d.actions[i], self.ee_pos) == "left" for i in idx])

    def _hidden(self, d, idx):
        inputs, _, _, _ = self.trainer._inputs(self._batch(d, idx))
        # left padding: the last token is real
        return self.model.vlm_hidden_states(inputs)[:, -1]

    def _logits(self, d, idx):
        return self.head(self._hidden(d, idx))

    # --- train and probe ------------------------------------------------------------------
    def step(self, step: int, steps: int, warmup: int = 100) -> dict:
        import torch

        lr = self.lr * min(1.0, step / warmup) * 0.5 * (
            1 + math.cos(math.pi * max(0, step - warmup) / max(1, steps - warmup)))
        idx = self.rng.choice(self.train_idx, size=self.batch_size, replace=True)
        if self.readout == "flow":
            for g in self.trainer.opt.param_groups:
                g["lr"] = lr
            return self.trainer.train_step(self._batch(self.data, idx))
        for g in self.opt.param_groups:
            g["lr"] = lr
        ce = torch.nn.functional.cross_entropy
        y = torch.from_numpy(self._left(self.data, idx).astype(np.int64))
        hidden = self._hidden(self.data, idx)
        loss = ce(self.head(hidden), y)
        out = {"ce": float(loss.detach())}
        if self.aux:
            y_aux = torch.from_numpy(self._left(self.data, idx, self.aux).astype(np.int64))
            aux = ce(self.aux_head(hidden), y_aux)
            out["aux_ce"] = float(aux.detach())
            loss = loss + aux
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, 1.0)
        self.opt.step()
        return out

    def probe(self, d, cubes: list | None = None) -> tuple[int, int]:
        """(first frames whose arm agrees with the expert's, first frames probed); with a list
        `cubes` (flow only), the rows choice_probe.cube_figures takes are appended to it."""
        import torch

        from xr1_policy_node.data.view_questions import named_colour
        from xr1_policy_node.recording.demo_format import scene_of

        from .choice_probe import moving_arm

        n = min(self.probe_n, len(d.instructions))
        firsts = np.array([int(np.flatnonzero(d.episode == ep)[0]) for ep in range(n)])
        self.model.eval()
        ok = 0
        with torch.inference_mode():
            for part in np.array_split(firsts, max(1, n // 25)):
                if self.readout == "classify":
                    pred = self._logits(d, part).argmax(-1).numpy() == 1
                else:
                    inputs, state, _, _ = self.trainer._inputs(self._batch(d, part))
                    noise = torch.zeros(len(part), self.cfg.chunk_size, self.cfg.action_dim)
                    chunk, _ = self.model.sample(inputs, state, noise)
                    acts = self.trainer.norm.denormalise_actions(chunk.numpy())
                    pred = np.array([moving_arm(a, self.ee_pos) == "left" for a in acts])
                    if cubes is not None:
                        for i, a in zip(part, acts, strict=True):
                            ep = int(d.episode[i])
                            colour = named_colour(d.instructions[ep]) or "?"
                            expert = moving_arm(d.actions[i], self.ee_pos)
                            cubes.append((scene_of(d.sources[ep]), colour, expert,
                                          a[-1, self.both], np.asarray(d.actions[i])[-1, self.both]))
                ok += int((pred == self._left(d, part)).sum())
        self.model.train()
        return ok, n

    def train(self, steps: int, probe_every: int):
        from .choice_probe import cube_figures

        t0 = time.monotonic()
        for step in range(1, steps + 1):
            losses = self.step(step, steps)
            if step % probe_every == 0 or step == steps:
                rec = {"step": step, **{k: round(v, 4) for k, v in losses.items()},
                       "train_first_frames": self.probe(self.data),
                       "minutes": round((time.monotonic() - t0) / 60, 1)}
                if self.unseen is not None:
                    cubes: list | None = [] if self.readout == "flow" else None
                    rec["unseen_first_frames"] = self.probe(self.unseen, cubes)
                    for side, (nearer, n) in cube_figures(cubes or []).items():
                        if n:  # only bags recorded with --all-targets pair up
                            rec[f"unseen_named_cube_{side.replace(' ', '_')}"] = (nearer, n)
                yield rec


LABELS = ("arm", "red-in-left-wrist")


def _side(cfg) -> tuple[int, int]:
    side = int(round(math.sqrt(cfg.max_pixels)))
    return side, side


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", required=True,
                    help="dataset cache of first-frame bags (train --cache ... --min-samples 1)")
    ap.add_argument("--unseen", nargs="*", default=None, help="first-frame bags of unseen seeds")
    ap.add_argument("--readout", choices=("flow", "classify"), default="flow")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--probe-every", type=int, default=500)
    ap.add_argument("--probe-n", type=int, default=200, help="first frames probed per set")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--init-std", type=float, default=0.0, help="0: the preset's")
    ap.add_argument("--vlm-width", type=int, default=0, help="0: the preset's (64)")
    ap.add_argument("--rope-theta", type=float, default=0.0, help="0: the preset's")
    ap.add_argument("--image-side", type=int, default=0, help="0: the preset's (64)")
    ap.add_argument("--label", choices=LABELS, default="arm",
                    help="classify's target: the expert's arm, or red in the left wrist view")
    ap.add_argument("--blank", nargs="*", default=[], help="views shown black (ablation)")
    ap.add_argument("--view-qa", type=float, default=0.0, metavar="WEIGHT",
                    help="flow: co-train on questions about the wrist views at this weight")
    ap.add_argument("--view-qa-where", type=float, default=0.0, metavar="P",
                    help="with --view-qa: the share of questions asking where a camera sees a cube")
    ap.add_argument("--view-qa-target", type=float, default=0.0, metavar="P",
                    help="with --view-qa: the share asking where a camera sees the task's cube")
    ap.add_argument("--aux", choices=LABELS[1:], default="",
                    help="classify: a second head on this word-free target, trained alongside")
    a = ap.parse_args(argv)
    cfg = bench_config(a.init_std, a.vlm_width, a.rope_theta, a.image_side, a.view_qa)
    bench = Bench(cfg, a.cache, a.unseen, a.readout, a.seed, a.lr, probe_n=a.probe_n,
                  label=a.label, blank=tuple(a.blank), aux=a.aux, where=a.view_qa_where,
                  target=a.view_qa_target)
    for rec in bench.train(a.steps, a.probe_every):
        print(json.dumps(rec), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
