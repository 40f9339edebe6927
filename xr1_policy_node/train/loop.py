"""Fine-tuning loop around the model's `Trainer.train_step` (flow + Choice Policy loss, clean
prefixes with p = 0.5 as XR-0): batches, LR schedule, periodic resumable checkpoints,
validation action MSE, history for the loss curve.

Determinism: the batch of step s and every draw of its loss (noise, tau, prefix, questions)
are seeded from (seed, s, micro-batch) (global_batch.py), so a run killed and resumed from its
last checkpoint continues bit-identically to one that was never interrupted, and the number of
processes sharing a step does not change its losses (only the gradients' summation order).
One process or many (torchrun, distributed.py), the model runs through an `Engine` (plain, DDP
or FSDP); rank 0 alone writes checkpoints and reports, the others wait for it.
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

from .distributed import World
from .engine import Engine
from .global_batch import BatchPlan, micro_seed, question_rng
from .progress import Progress
from .state import latest, read_train_state, save_train_state, swap_in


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
    grad_accum: int = 1  # micro-batches per process per step (batch_size / (processes x this) each)
    shard: str = "none"  # "none" (DDP when there are several processes) or "fsdp" (engine.py)
    precision: str = "saved"  # "saved": the checkpoint's dtype; "bf16": mixed, fp32 master weights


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
    """Owns model, optimizer and data; `run()` trains until `steps` (resuming if possible).
    world: this process's place in a torchrun run (distributed.py); None: one process."""

    def __init__(self, init_ckpt: Path | str, data: SampleArrays, train_idx: np.ndarray,
                 val_idx: np.ndarray, norm: NormStats, out: Path | str, opt: TrainOptions,
                 world: World | None = None) -> None:
        from xr1_policy_node.model.checkpoint import load_config, load_weights

        if opt.threads:
            torch.set_num_threads(opt.threads)
        torch.manual_seed(opt.seed)
        self.world = world = world or World()
        self.plan = BatchPlan(opt.batch_size, world.size, opt.grad_accum)
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.opt = opt
        self.data = data
        self.train_idx = np.asarray(train_idx)
        self.val_idx = np.asarray(val_idx)
        if self.train_idx.size == 0:
            raise ValueError("no training samples")
        # bf16 is mixed precision: fp32 weights (the checkpoint's config keeps its own dtype)
        saved_dtype = load_config(init_ckpt).dtype
        model, _, tokenizer = load_checkpoint(init_ckpt, device=world.device,
                                              dtype="float32" if opt.precision == "bf16" else None)
        model.cfg = model.cfg.replace(dtype=saved_dtype)
        if data.action_rate_hz > 0:  # the checkpoints it saves record the data's action rate
            model.cfg = model.cfg.replace(action_rate_hz=float(data.action_rate_hz))
        if opt.freeze_embeddings:
            model.model.language_model.embed_tokens.weight.requires_grad_(False)
        self.tokenizer = tokenizer
        self.norm = norm
        self.pre = Preprocessor(model.cfg, tokenizer)
        self.step = 0
        self.history: list[dict] = []
        resume = latest(self.out)
        if resume is not None:  # the weights before sharding: every rank reads the whole file
            load_weights(resume, model)
        self.engine = Engine(model, world, opt.shard, opt.precision)
        optimizer = torch.optim.AdamW(self.engine.parameters(), lr=opt.lr, weight_decay=0.0)
        self.trainer = Trainer(model, self.pre, norm, optimizer=optimizer, lr=opt.lr, seed=opt.seed)
        self._draw_p = draw_probabilities(data.episode[self.train_idx], opt.early_frames,
                                          opt.early_weight)
        if resume is not None:
            self._resume(resume)
        world.same(self.step, "the step this run resumes from")

    @property
    def model(self):
        return self.trainer.model

    # --- batches -------------------------------------------------------------------------
    def batch(self, idx: np.ndarray, questions: np.random.Generator | None = None) -> TrainBatch:
        cfg = self.model.cfg
        qa = questions if cfg.view_qa_weight > 0 else None
        return sample_batch(self.data, idx, qa, cfg.view_qa_where, cfg.view_qa_target)

    def train_step(self) -> dict[str, float]:
        """One optimiser step on the global batch of `self.step`: this rank's micro-batches,
        each agreed on by every rank before its backward; returns the global mean losses."""
        plan, world, seed, m = self.plan, self.world, self.opt.seed, self.plan.micro
        for group in self.trainer.opt.param_groups:
            group["lr"] = lr_at(self.step, self.opt)
        idx = plan.samples(seed, self.step, self.train_idx, self._draw_p)
        self.model.train()
        self.trainer.opt.zero_grad(set_to_none=True)
        mine = plan.micro_batches(world.rank)
        parts, keys = [], None
        for n, j in enumerate(mine):
            with self.engine.micro_batch(sync=n == len(mine) - 1):
                losses, error = None, None
                try:
                    self.trainer.gen.manual_seed(micro_seed(seed, self.step, j))
                    torch.manual_seed(micro_seed(seed, self.step, j))
                    b = self.batch(idx[j * m:(j + 1) * m], question_rng(seed, self.step, j))
                    losses = self.engine.run(lambda b=b: self.trainer.losses(b))
                except Exception as e:  # told to every rank, then raised on every rank
                    error = e
                world.agree(error, f"at step {self.step + 1} (micro-batch {j})")
                with world.collective(f"the gradients of step {self.step + 1}"):
                    (losses["total"] / plan.accum).backward()
            keys = sorted(losses)
            parts.append(torch.stack([losses[k].detach().float() for k in keys]))
        with world.collective(f"the optimiser step {self.step + 1}"):  # FSDP: the norm's reduce
            grad_norm = self.engine.clip_grad_norm(self.trainer.max_grad_norm)
            self.trainer.opt.step()
        mean = world.mean(torch.stack(parts).mean(dim=0).cpu())
        return {**{k: float(v) for k, v in zip(keys, mean, strict=True)}, "grad_norm": grad_norm}

    # --- checkpoints ---------------------------------------------------------------------
    def save(self, name: str = "last") -> Path:
        """Rank 0 writes `name/` atomically (a temp dir swapped in); every rank returns once it
        is in place. Under FSDP the tensors are gathered first, by every rank."""
        state = self.engine.model_state()
        optimizer = self.engine.optimizer_state(self.trainer.opt)
        final = self.out / name
        if self.world.main:
            tmp = self.out / f"{name}.tmp"
            if tmp.exists():
                shutil.rmtree(tmp)
            save_checkpoint(tmp, state, self.norm, self.tokenizer)
            save_train_state(tmp, optimizer, self.trainer.gen,
                             {"step": self.step, "options": asdict(self.opt),
                              "batch_plan": self.plan.describe(), "history": self.history})
            swap_in(tmp, final)
        self.world.wait_for_main()
        return final

    def snapshot(self, name: str) -> None:
        """A plain policy checkpoint `name/` (no optimizer), by rank 0."""
        state = self.engine.model_state()
        if self.world.main:
            save_checkpoint(self.out / name, state, self.norm, self.tokenizer)
        self.world.wait_for_main()

    def _resume(self, path: Path) -> None:
        from safetensors.torch import load_file

        tensors, info = read_train_state(path)
        # directories from before the global-step sampler: one process, the batch one pass
        saved = info.get("batch_plan") or BatchPlan(int(info["options"]["batch_size"])).describe()
        self.plan.check_resume(saved, str(path))
        self.engine.load_optimizer_state(self.trainer.opt, tensors, info["optimizer"])
        self.step = int(info["step"])
        self.history = list(info.get("history", []))
        norm = load_file(str(path / "norm_stats.safetensors"))
        for k in NormStats.TENSORS:
            if not np.array_equal(norm[k].numpy(), getattr(self.norm, k)):
                raise ValueError(f"{path}: norm stats {k} differ from this run's data; resume with "
                                 f"the same data, or start in a fresh directory")
        if self.world.main:
            print(f"[train] resumed from {path} at step {self.step} (written by "
                  f"{saved['world_size']} process(es), now {self.world.size})", flush=True)

    # --- validation ----------------------------------------------------------------------
    def validate(self) -> float:
        """Action MSE (normalised units, unmasked dims) of the flow head from fixed noise
        (every rank computes the same, through the engine: a sharded model needs them all)."""
        if self.val_idx.size == 0:
            return float("nan")
        model, cfg = self.model, self.model.cfg
        model.eval()
        # spread over every held-out episode and phase, not the first frames of the first one
        pick = np.unique(np.linspace(0, self.val_idx.size - 1, self.opt.val_samples).round())
        idx = self.val_idx[pick.astype(int)]
        errs = []
        gen = torch.Generator(device=model.device).manual_seed(1234)  # fixed noise: comparable
        mask = torch.from_numpy(self.data.action_mask).to(model.device)
        with torch.no_grad():
            for start in range(0, idx.size, 32):
                part = idx[start:start + 32]
                b = sample_batch(self.data, part)  # no questions

                def one(b=b):
                    inputs, state, acts, _ = self.trainer._inputs(b)
                    noise = torch.randn((len(b.observations), cfg.chunk_size, cfg.action_dim), generator=gen,
                                        device=model.device)
                    pred, _ = model.sample(inputs, state, noise)
                    return ((pred.float() - acts) ** 2)[..., mask].mean(dim=(1, 2))

                errs.append(self.engine.run(one))
        return float(torch.cat(errs).mean())

    # --- the loop ------------------------------------------------------------------------
    def run(self, progress: bool = True, until: int | None = None) -> Path:
        """Train to `opt.steps`. until: stop after that step as if killed (no extra save)."""
        opt, world = self.opt, self.world
        stop = opt.steps if until is None else min(until, opt.steps)
        t_start = time.monotonic()
        show = Progress(world, self.out, opt.steps, self.step, progress)
        try:
            while self.step < stop:
                t0 = time.monotonic()
                losses = self.train_step()
                samples_per_s = opt.batch_size / max(time.monotonic() - t0, 1e-9)
                self.step += 1
                rec = {"step": self.step, "lr": lr_at(self.step - 1, opt), **losses}
                if self.step % opt.val_every == 0 or self.step == opt.steps:
                    rec["val_mse"] = self.validate()
                self.history.append(rec)
                show.step(rec, samples_per_s)
                # every rank stops alike: when any rank's clock ran out
                out_of_time = self._agreed_out_of_time(t_start)
                if self.step % opt.ckpt_every == 0 or self.step == opt.steps or out_of_time:
                    self.save()
                    if world.main:
                        self.write_report()
                    show.flush()
                if opt.keep_every and self.step % opt.keep_every == 0:
                    self.snapshot(f"step_{self.step:06d}")
                if out_of_time:
                    if world.main:
                        print(f"[train] time budget of {opt.max_minutes} min reached at step "
                              f"{self.step}", flush=True)
                    break
        finally:
            show.close()
        return self.out / "last"

    def _agreed_out_of_time(self, t_start: float) -> bool:
        if self.opt.max_minutes <= 0:
            return False
        late = float(time.monotonic() - t_start > 60 * self.opt.max_minutes)
        return bool(self.world.mean(torch.tensor([late]))[0] > 0)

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
