"""One rank of the distributed training tests, started by torchrun (or alone, as one process).

It trains the tiny `xr1-small` config on synthetic samples that every rank makes alike from a
seed, through the trainer's own code (FineTuner, init_world), and leaves the history in the
run's last/train_state.json. Options for the failure tests: --poison-step S puts a NaN into one
sample that only the last rank draws at step S (bad input: that rank's step raises);
--die-after N: the last rank kills itself (SIGKILL) once step N is done; --hang-after N: it
sleeps instead, and the others' next collective times out; --pause-after N: every rank
sleeps after step N, for the test to kill the run there (its step N is not checkpointed).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import torch

from xr1_policy_node.data.dataset import SampleArrays, norm_stats
from xr1_policy_node.train.distributed import (
    RankFailed,
    announce_sigterm,
    close_world,
    init_world,
)
from xr1_policy_node.train.global_batch import BatchPlan
from xr1_policy_node.train.loop import FineTuner, TrainOptions

INSTRUCTIONS = ("put the red cube in the left bin", "put the blue cube in the right bin")
EPISODES, PER_EPISODE = 4, 6


def synthetic(seed: int = 0) -> SampleArrays:
    """EPISODES x PER_EPISODE samples with the xr1-small shapes (views 64x64, state 38,
    chunks 30 x 19)."""
    rng = np.random.default_rng(seed)
    n = EPISODES * PER_EPISODE
    images = {cam: rng.integers(0, 256, (n, 64, 64, 3), dtype=np.uint8)
              for cam in ("ego", "left_wrist", "right_wrist")}
    return SampleArrays(
        images=images, states=rng.normal(size=(n, 38)).astype(np.float32),
        actions=rng.normal(scale=0.1, size=(n, 30, 19)).astype(np.float32),
        action_mask=np.ones(19, bool), episode=np.repeat(np.arange(EPISODES), PER_EPISODE).astype(np.int32),
        instructions=[INSTRUCTIONS[e % 2] for e in range(EPISODES)],
        sources=[f"synthetic_{e}" for e in range(EPISODES)])


def untied_checkpoint(out: Path) -> Path:
    """xr1-small with its own LM head (not the embedding's, as xr1-10b): no loss of this
    training uses it, so DDP must look for unused parameters."""
    from xr1_policy_node.model.checkpoint import save_checkpoint
    from xr1_policy_node.model.modeling import XR1Model
    from xr1_policy_node.model.norm import NormStats
    from xr1_policy_node.train.preset import build_tokenizer, small_config

    tok = build_tokenizer(" ".join(INSTRUCTIONS))
    cfg = small_config(vocab_size=len(tok))
    cfg = cfg.replace(vlm={**cfg.vlm, "tie_word_embeddings": False})
    torch.manual_seed(3)
    model = XR1Model(cfg)
    assert not model.tied
    return save_checkpoint(out, model, NormStats.identity(cfg.state_dim, cfg.chunk_size,
                                                           cfg.action_dim), tok)


def options(args: argparse.Namespace) -> TrainOptions:
    return TrainOptions(steps=args.steps, batch_size=args.batch_size, lr=1e-3, warmup=2,
                        ckpt_every=args.ckpt_every, val_every=args.steps, val_samples=2, threads=1,
                        seed=args.seed, grad_accum=args.grad_accum, shard=args.shard,
                        precision=args.precision)


def split(arrays: SampleArrays) -> tuple[np.ndarray, np.ndarray]:
    idx = np.arange(len(arrays))
    return idx[:-PER_EPISODE], idx[-PER_EPISODE:]  # the last episode held out


def poison(arrays: SampleArrays, opt: TrainOptions, world_size: int, step: int) -> int:
    """Put NaN into a sample that, at `step` (1-based), only the last rank's micro-batches hold."""
    plan = BatchPlan(opt.batch_size, world_size, opt.grad_accum)
    train_idx, _ = split(arrays)
    drawn = plan.samples(opt.seed, step - 1, train_idx, None)
    mine = drawn[plan.micro_batches(world_size - 1)[0] * plan.micro:]
    others = set(drawn[:plan.micro_batches(world_size - 1)[0] * plan.micro].tolist())
    sample = next(int(i) for i in mine if int(i) not in others)
    arrays.actions[sample, 0, 0] = np.nan
    return sample


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--init", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--steps", type=int, default=4)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--grad-accum", type=int, default=1)
    p.add_argument("--ckpt-every", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shard", default="none")
    p.add_argument("--precision", default="saved")
    p.add_argument("--timeout", type=float, default=20.0)
    p.add_argument("--poison-step", type=int, default=0)
    p.add_argument("--die-after", type=int, default=0)
    p.add_argument("--hang-after", type=int, default=0)
    p.add_argument("--pause-after", type=int, default=0)
    args = p.parse_args()
    torch.set_num_threads(1)
    world = init_world(args.timeout, "cpu")
    announce_sigterm(world)
    opt = options(args)
    arrays = synthetic()
    train_idx, val_idx = split(arrays)
    norm = norm_stats(arrays.states[train_idx], arrays.actions[train_idx])
    if args.poison_step:
        poison(arrays, opt, world.size, args.poison_step)
    try:
        tuner = FineTuner(args.init, arrays, train_idx, val_idx, norm, args.out, opt, world)
        last = world.size - 1
        if args.pause_after:  # every rank waits there, to be killed (SIGKILL) by the test
            tuner.run(progress=False, until=args.pause_after)
            print(f"rank {world.rank} paused after step {tuner.step}", flush=True)
            time.sleep(3600)
        if args.die_after or args.hang_after:
            tuner.run(progress=False, until=args.die_after or args.hang_after)
            if world.rank == last and args.die_after:
                print(f"rank {world.rank} at t={time.time():.3f}: killing myself after step "
                      f"{tuner.step}", flush=True)
                os.kill(os.getpid(), signal.SIGKILL)
            if world.rank == last:  # hangs: the others' next collective times out
                print(f"rank {world.rank}: hanging after step {tuner.step}", flush=True)
                time.sleep(3600)
        tuner.run(progress=False)
    except RankFailed as e:
        print(f"rank {world.rank} at t={time.time():.3f}: {e}", file=sys.stderr, flush=True)
        return 1
    except Exception as e:
        print(f"rank {world.rank} at t={time.time():.3f} failed: {type(e).__name__}: {e}",
              file=sys.stderr, flush=True)
        return 2
    finally:
        close_world(world)
    return 0


if __name__ == "__main__":
    sys.exit(main())
