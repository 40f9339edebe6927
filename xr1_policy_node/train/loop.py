"""Fine-tuning loop around the model's `Trainer.train_step` (flow + Choice Policy loss, clean
prefixes with p = 0.5 as XR-0): batches, LR schedule, periodic resumable checkpoints,
validation action MSE, history for the loss curve.

Determinism: batches come from a numpy Generator, the loss's noise/tau/prefix draws from the
Trainer's torch Generator; both are saved with the optimizer, so a run killed and resumed from
its last checkpoint continues bit-identically to one that was never interrupted.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from xr1_policy_node.data.dataset import SampleArrays
from xr1_policy_node.data.view_questions import ANSWERS, view_questions
from xr1_policy_node.model.checkpoint import load_checkpoint, save_checkpoint
from xr1_policy_node.model.norm import NormStats
from xr1_policy_node.model.observation import Observation
from xr1_policy_node.model.prompt import Preprocessor
from xr1_policy_node.model.train import TrainBatch, Trainer

from .state import latest, load_train_state, save_train_state, swap_in


@dataclass(frozen=True)
class TrainOptions:
    steps: int = 2000  # optimizer steps in total
    batch_size: int = 16
    lr: float = 1e-3  # peak learning rate (AdamW)
    warmup: int = 100  # linear warm-up steps, then cosine decay to lr_min
    lr_min: float = 1e-5
    seed: int = 0  # batches, noise, tau and prefix draws
    ckpt_every: int = 200  # steps between resumable checkpoints
    val_every: int = 200  # steps between validation passes
    val_samples: int = 64  # validation samples (from held-out episodes)
    max_minutes: float = 0.0  # stop (with a checkpoint) after this wall time; 0 = no limit
    keep_every: int = 0  # also keep a policy snapshot `step_<n>/` every n steps (0 = none)
    threads: int = 0  # torch threads; 0 = leave torch's default
    # Draw the first `early_frames` samples of every episode `early_weight` times as often.
    # They are the only ones in which the state does not yet show which arm is moving, so
    # the choice of cube (from instruction and images) is learnt from them alone.
    early_frames: int = 0
    early_weight: float = 1.0
    # Keep the token embedding (tied with the LM head) at its initial values. With Qwen3's
    # 151,936-row vocabulary its dense gradient and AdamW update cost as much as the rest of
    # a small model's step (xr1-small: 2.0 vs 3.6 steps/s); random rows still tell the
    # instruction's tokens apart, and no loss here trains the LM head.
    freeze_embeddings: bool = False


def lr_at(step: int, opt: TrainOptions) -> float:
    if step < opt.warmup:
        return opt.lr * (step + 1) / opt.warmup
    u = min(1.0, (step - opt.warmup) / max(1, opt.steps - opt.warmup))
    return opt.lr_min + 0.5 * (opt.lr - opt.lr_min) * (1 + math.cos(math.pi * u))


def draw_probabilities(episode: np.ndarray, early_frames: int, weight: float) -> np.ndarray | None:
    """Per-sample draw probabilities (None = uniform): the first `early_frames` samples of each
    episode (samples are stored in episode order) weigh `weight`, the others 1."""
    if early_frames <= 0 or weight == 1.0:
        return None
    if not (weight > 0 and math.isfinite(weight)):
        raise ValueError(f"early_weight must be finite and > 0, got {weight}")
    starts = np.r_[True, episode[1:] != episode[:-1]]
    first = np.maximum.accumulate(np.where(starts, np.arange(episode.size), 0))
    w = np.where(np.arange(episode.size) - first < early_frames, weight, 1.0)
    return w / w.sum()


def sample_batch(d: SampleArrays, idx: np.ndarray, questions: np.random.Generator | None = None,
                 where: float = 0.0, target: float = 0.0) -> TrainBatch:
    """The TrainBatch of samples `idx` of a dataset (views, state, instruction, actions, mask,
    executing chunks; with a generator, a question about a view of each, a share `target` of
    them asking where the instruction's cube is, a share `where` of the rest where a cube is)."""
    obs = [Observation({cam: np.asarray(d.images[cam][i]) for cam in d.images}, d.states[i])
           for i in idx]
    instructions = [d.instructions[d.episode[i]] for i in idx]
    qa = None if questions is None else view_questions([o.images for o in obs], questions, where,
                                                       target, instructions)
    choices = None if qa is None else ANSWERS
    return TrainBatch(obs, instructions, d.actions[idx],
                      np.repeat(d.action_mask[None], len(idx), 0),
                      committed=None if d.committed is None else np.asarray(d.committed[idx]),
                      questions=qa, answer_choices=choices)


class FineTuner:
    """Owns model, optimizer and data; `run()` trains until `steps` (resuming if possible)."""

    def __init__(self, init_ckpt: Path | str, data: SampleArrays, train_idx: np.ndarray,
                 val_idx: np.ndarray, norm: NormStats, out: Path | str, opt: TrainOptions) -> None:
        if opt.threads:
            torch.set_num_threads(opt.threads)
        torch.manual_seed(opt.seed)
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.opt = opt
        self.data = data
        self.train_idx = np.asarray(train_idx)
        self.val_idx = np.asarray(val_idx)
        if self.train_idx.size == 0:
            raise ValueError("no training samples")
        model, _, tokenizer = load_checkpoint(init_ckpt)
        if data.action_rate_hz > 0:  # the checkpoints it saves record the data's action rate
            model.cfg = model.cfg.replace(action_rate_hz=float(data.action_rate_hz))
        if opt.freeze_embeddings:
            model.model.language_model.embed_tokens.weight.requires_grad_(False)
        self.tokenizer = tokenizer
        self.norm = norm
        self.pre = Preprocessor(model.cfg, tokenizer)
        self.trainer = Trainer(model, self.pre, norm, lr=opt.lr, seed=opt.seed)
        self.sampler = np.random.default_rng(opt.seed)
        self._draw_p = draw_probabilities(data.episode[self.train_idx], opt.early_frames,
                                          opt.early_weight)
        self.step = 0
        self.history: list[dict] = []
        resume = latest(self.out)
        if resume is not None:
            self._resume(resume)

    @property
    def model(self):
        return self.trainer.model

    # --- batches -------------------------------------------------------------------------
    def batch(self, idx: np.ndarray) -> TrainBatch:
        cfg = self.model.cfg
        qa = self.sampler if cfg.view_qa_weight > 0 else None
        return sample_batch(self.data, idx, qa, cfg.view_qa_where, cfg.view_qa_target)

    # --- checkpoints ---------------------------------------------------------------------
    def save(self, name: str = "last") -> Path:
        tmp = self.out / f"{name}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        save_checkpoint(tmp, self.model, self.norm, self.tokenizer)
        save_train_state(tmp, self.trainer.opt, self.trainer.gen, self.sampler,
                         {"step": self.step, "options": asdict(self.opt), "history": self.history})
        final = self.out / name
        swap_in(tmp, final)
        return final

    def _resume(self, path: Path) -> None:
        from safetensors.torch import load_file

        from xr1_policy_node.model.checkpoint import load_weights

        load_weights(path, self.model)
        info = load_train_state(path, self.trainer.opt, self.trainer.gen, self.sampler)
        self.step = int(info["step"])
        self.history = list(info.get("history", []))
        norm = load_file(str(path / "norm_stats.safetensors"))
        for k in NormStats.TENSORS:
            if not np.array_equal(norm[k].numpy(), getattr(self.norm, k)):
                raise ValueError(f"{path}: norm stats {k} differ from this run's data; resume with "
                                 f"the same data, or start in a fresh directory")
        print(f"[train] resumed from {path} at step {self.step}", flush=True)

    # --- validation ----------------------------------------------------------------------
    def validate(self) -> float:
        """Action MSE (normalised units, unmasked dims) of the flow head from fixed noise."""
        if self.val_idx.size == 0:
            return float("nan")
        model, cfg = self.model, self.model.cfg
        model.eval()
        # spread over every held-out episode and phase, not the first frames of the first one
        pick = np.unique(np.linspace(0, self.val_idx.size - 1, self.opt.val_samples).round())
        idx = self.val_idx[pick.astype(int)]
        errs = []
        gen = torch.Generator().manual_seed(1234)  # fixed noise: comparable across steps
        mask = torch.from_numpy(self.data.action_mask)
        with torch.inference_mode():
            for start in range(0, idx.size, 32):
                part = idx[start:start + 32]
                b = sample_batch(self.data, part)  # no questions: they draw from the sampler
                inputs, state, acts, _ = self.trainer._inputs(b)
                noise = torch.randn((len(part), cfg.chunk_size, cfg.action_dim), generator=gen)
                pred, _ = model.sample(inputs, state, noise)
                errs.append(((pred - acts) ** 2)[..., mask].mean(dim=(1, 2)))
        return float(torch.cat(errs).mean())

    # --- the loop ------------------------------------------------------------------------
    def run(self, progress: bool = True, until: int | None = None) -> Path:
        """Train to `opt.steps`. until: stop after that step as if killed (no extra save)."""
        from tqdm import tqdm

        opt = self.opt
        stop = opt.steps if until is None else min(until, opt.steps)
        t_start = time.monotonic()
        bar = tqdm(total=opt.steps, initial=self.step, desc="train", unit="step",
                   disable=not progress, mininterval=2.0)
        while self.step < stop:
            for group in self.trainer.opt.param_groups:
                group["lr"] = lr_at(self.step, opt)
            idx = self.sampler.choice(self.train_idx, size=opt.batch_size, replace=True,
                                      p=self._draw_p)
            losses = self.trainer.train_step(self.batch(idx))
            self.step += 1
            rec = {"step": self.step, "lr": lr_at(self.step - 1, opt), **losses}
            if self.step % opt.val_every == 0 or self.step == opt.steps:
                rec["val_mse"] = self.validate()
            self.history.append(rec)
            bar.update(1)
            bar.set_postfix(loss=f"{losses['total']:.3f}", flow=f"{losses['flow']:.3f}",
                            **({"val": f"{rec['val_mse']:.3f}"} if "val_mse" in rec else {}))
            out_of_time = opt.max_minutes > 0 and time.monotonic() - t_start > 60 * opt.max_minutes
            if self.step % opt.ckpt_every == 0 or self.step == opt.steps or out_of_time:
                self.save()
                self.write_report()
            if opt.keep_every and self.step % opt.keep_every == 0:
                save_checkpoint(self.out / f"step_{self.step:06d}", self.model, self.norm, self.tokenizer)
            if out_of_time:
                print(f"[train] time budget of {opt.max_minutes} min reached at step {self.step}",
                      flush=True)
                break
        bar.close()
        return self.out / "last"

    def write_report(self) -> None:
        (self.out / "history.json").write_text(json.dumps(self.history))
        plot_history(self.history, self.out / "loss.png")


def plot_history(history: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([h["step"] for h in history])
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for key in ("total", "flow", "wta", "score"):
        v = np.array([h[key] for h in history])
        k = max(1, len(v) // 100)  # moving average: the raw curve is noisy at batch 16
        smooth = np.convolve(v, np.ones(k) / k, mode="valid")
        ax[0].plot(steps[k - 1:], smooth, label=key)
    ax[0].set_yscale("log")
    ax[0].set_xlabel("step")
    ax[0].set_title("training loss (moving average)")
    ax[0].legend()
    val = [(h["step"], h["val_mse"]) for h in history if "val_mse" in h and np.isfinite(h["val_mse"])]
    if val:
        ax[1].plot(*zip(*val, strict=True), marker="o")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("step")
    ax[1].set_title("validation action MSE (normalised)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
