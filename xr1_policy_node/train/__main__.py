"""`python -m xr1_policy_node.train --data BAGS... --init PRESET|CKPT --out DIR [...]`.

Fine-tunes a policy on demonstration bags: from a random init of a preset (`xr1-small`, or any
model preset whose state/action dims fit the robot) or from a checkpoint directory (a user's
real one). Norm stats are computed from the training episodes and stored with every saved
checkpoint. Re-running the same command in the same --out resumes from `DIR/last`.
Outputs: DIR/last (resumable checkpoint), DIR/loss.png, DIR/history.json, DIR/tensorboard/
(scalars), and --export DIR (the plain policy checkpoint, loadable by `Policy.from_checkpoint`
and the node).

Many processes: `torchrun --nproc_per_node N -m xr1_policy_node.train ...` (DDP, or --shard
fsdp). --batch-size is the global batch, cut into N x --grad-accum equal micro-batches; the
losses do not depend on N for a given micro-batch size (docs/TRAINING.md). Rank 0 prepares the
data cache and the init checkpoint and writes every checkpoint; the others wait for it.
"""

from __future__ import annotations

import os

# Idle OpenMP threads sleep instead of spinning, so --threads 2+ does not starve the other
# processes sharing the cores (or its own threads). libgomp reads this when torch loads it,
# hence before any import below; a value set by the user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from .distributed import (
    DEFAULT_TIMEOUT_S,
    RankFailed,
    announce_sigterm,
    close_world,
    init_world,
)

POLICY_FILES = ("config.json", "model.safetensors", "norm_stats.safetensors", "tokenizer.json",
                "tokenizer_config.json")


def _config_for(init: str, seed: int, out: Path, tokenizer: str = "qwen3", image_side: int = 0):
    """(model config, a function making the init checkpoint once the instructions are known).
    image_side (0: the preset's or the checkpoint's own): the views' size."""
    from xr1_policy_node.model.checkpoint import init_checkpoint, load_config
    from xr1_policy_node.model.presets import PRESETS, get_preset

    from .preset import IMAGE_SIDE, PRESET_NAME, init_small_checkpoint, small_config

    if init == PRESET_NAME:
        side = image_side or IMAGE_SIDE
        cfg = small_config(None if tokenizer == "qwen3" else 1, side)  # sizes only: the data's key
        return cfg, lambda instr: init_small_checkpoint(out / "init", seed, instr, tokenizer, side)
    if init in PRESETS:
        cfg = get_preset(init)
        return cfg, lambda instr: init_checkpoint(cfg, seed, out / "init")
    path = Path(init)
    cfg = load_config(path)
    if not image_side:
        return cfg, lambda instr: path
    # The ViT's patches and the 2x2 merge take any multiple of 32: a checkpoint can be
    # fine-tuned at another view size, from a copy whose config says so.
    if image_side % 32:
        raise SystemExit(f"--image-side {image_side}: a multiple of 32, please")
    sizes = {"max_pixels": image_side * image_side,
             "min_pixels": min(cfg.min_pixels, image_side * image_side)}
    cfg = dataclasses.replace(cfg, **sizes)
    return cfg, lambda instr: _with_config(path, out / "init", **sizes)


def load_data(args: argparse.Namespace, cfg):
    from xr1_policy_node.data.dataset import arrays_from_bags, load_cache
    from xr1_policy_node.data.reader import DatasetError, ReaderOptions, find_bags

    cache = Path(args.cache) if args.cache else None
    key = {"data": [str(p.resolve()) for p in find_bags(args.data)], "max_pixels": cfg.max_pixels,
           "min_pixels": cfg.min_pixels, "frame_stride": args.frame_stride,
           "include_failed": args.include_failed}
    if args.min_samples != ReaderOptions.min_samples:  # (caches built before the flag stay valid)
        key["min_samples"] = args.min_samples
    if args.topic_map:
        key["topic_map"] = Path(args.topic_map).read_text()
    if cache is not None and (cache / "index.json").is_file():
        try:
            arrays, meta = load_cache(cache)
        except DatasetError as e:  # an older cache version
            print(f"[train] {e}; rebuilding", flush=True)
            arrays, meta = None, {}
        if meta.get("key") == key:
            print(f"[train] data from cache {cache}: {len(arrays)} samples, "
                  f"{len(arrays.instructions)} episodes", flush=True)
            return arrays
        print(f"[train] cache {cache} was built from other data/sizes; rebuilding", flush=True)
        shutil.rmtree(cache)
    t0 = time.monotonic()
    reader = ReaderOptions(frame_stride=args.frame_stride, require_success=not args.include_failed,
                           min_samples=args.min_samples, topic_map=args.topic_map or "",
                           horizon=cfg.chunk_size)
    # With a cache, each recording goes to disk as it is read (a dataset larger than memory),
    # into a sibling renamed into place when complete; the arrays are memory-mapped from it.
    building = None if cache is None else cache.with_name(cache.name + ".partial")
    if building is not None:
        shutil.rmtree(building, ignore_errors=True)
    arrays, skipped = arrays_from_bags(args.data, cfg, reader, progress=True, cache=building,
                                       cache_meta={"key": key})
    print(f"[train] {len(arrays.instructions)} recordings used ({len(arrays)} samples), "
          f"{len(skipped)} skipped, in {time.monotonic() - t0:.0f} s", flush=True)
    for bag, reason in skipped.items():
        print(f"[train]   skipped {bag}: {reason}", flush=True)
    if building is not None:
        if cache.exists():
            shutil.rmtree(cache)
        building.rename(cache)
        arrays, _ = load_cache(cache)  # memory-mapped from where it now is
    return arrays


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", nargs="+", required=True, help="bag directories (or folders of them)")
    p.add_argument("--init", required=True, help="preset name (random init) or checkpoint directory")
    p.add_argument("--freeze-embeddings", action="store_true",
                   help="keep the token embedding at its init (with Qwen3's vocabulary it costs "
                        "half of a small model's step)")
    p.add_argument("--tokenizer", choices=("qwen3", "words"), default="qwen3",
                   help="xr1-small's tokenizer: Qwen3's own (no unknown words) or the earlier "
                        "word-level vocabulary of the data's instructions")
    p.add_argument("--image-side", type=int, default=0,
                   help="the views' size in pixels, a multiple of 32 (0: the preset's 64, or "
                        "the init checkpoint's own)")
    p.add_argument("--out", required=True, help="training directory (resumes when it has last/)")
    p.add_argument("--export", default=None, help="copy the final policy checkpoint here")
    p.add_argument("--export-noise-scale", type=float, default=None,
                   help="the exported checkpoint's noise_scale at inference (default: the "
                        "preset's 1, a sample of the flow; 0 integrates from the prior's mean)")
    p.add_argument("--cache", default=None, help="dataset cache directory (.npy, reused)")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--ckpt-every", type=int, default=200)
    p.add_argument("--val-every", type=int, default=200)
    p.add_argument("--keep-every", type=int, default=0, help="keep a policy snapshot every n steps")
    p.add_argument("--val-episodes", type=int, default=4, help="held-out episodes for validation")
    p.add_argument("--frame-stride", type=int, default=1, help="use every k-th chunk of a bag")
    p.add_argument("--topic-map", default="",
                   help="read any ROS 2 bag through this topic map (config/topic_maps/), labels "
                        "derived from the recorded motion: no /xr1/action_chunk needed")
    p.add_argument("--early-frames", type=int, default=0,
                   help="oversample the first N samples of each episode (where the cube is chosen)")
    p.add_argument("--early-weight", type=float, default=1.0, help="their draw weight (others 1)")
    p.add_argument("--max-minutes", type=float, default=0.0, help="wall-time budget (0 = none)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (2 trains xr1-small about 1.8x faster on an idle 2-core CPU; 1 keeps "
                        "a core free for whatever runs beside it)")
    p.add_argument("--include-failed", action="store_true",
                   help="also train on episodes whose /sim/milestones says not placed")
    p.add_argument("--norm-from-init", action="store_true",
                   help="keep the --init checkpoint's norm stats (a later stage that adds data, "
                        "e.g. extra first frames, must not change what its actions mean)")
    p.add_argument("--min-samples", type=int, default=5,
                   help="skip bags with fewer usable samples (1: first-frame bags)")
    p.add_argument("--no-prefix", action="store_true",
                   help="train without clean committed prefixes (default: on, p=0.5, 1..6)")
    p.add_argument("--prefix-noise", type=float, default=None, metavar="STD",
                   help="offset the clean prefixes by N(0, STD^2) in normalised units "
                        "(XR1Config.prefix_noise_std; default: the init checkpoint's)")
    p.add_argument("--tau-grid", type=float, default=None, metavar="P",
                   help="draw a flow sample's tau from the sampler's Euler points with "
                        "probability P (XR1Config.tau_grid_prob; default: the init checkpoint's)")
    p.add_argument("--prefix-source", choices=("label", "executed"), default=None,
                   help="what a clean prefix shows: the label's own first actions (the release) "
                        "or the chunk being executed at the frame, as the node serves it "
                        "(XR1Config.prefix_source; default: the init checkpoint's)")
    p.add_argument("--prefix-ease", type=int, default=None, metavar="STEPS",
                   help="with executed prefixes, ease the target from the prefix's end onto the "
                        "label over STEPS actions (XR1Config.prefix_ease_steps)")
    p.add_argument("--flow-prediction", choices=("velocity", "sample"), default=None,
                   help="what the DiT predicts: the velocity (the release) or the clean chunk "
                        "(XR1Config.flow_prediction; default: the init checkpoint's)")
    p.add_argument("--view-qa", type=float, default=None, metavar="WEIGHT",
                   help="co-train the VLM to answer which cube each wrist camera sees, next-token "
                        "loss at WEIGHT (XR1Config.view_qa_weight; default: the init "
                        "checkpoint's; 0 off)")
    p.add_argument("--view-qa-where", type=float, default=None, metavar="P",
                   help="the share P of those questions that ask where a camera sees a cube "
                        "(XR1Config.view_qa_where; default: the init checkpoint's)")
    p.add_argument("--view-qa-target", type=float, default=None, metavar="P",
                   help="the share P of those questions that give the task and ask where a "
                        "camera sees its cube (XR1Config.view_qa_target; default: the init "
                        "checkpoint's)")
    p.add_argument("--loss", choices=("paper", "release"), default=None,
                   help="the paper's flow MSE or the release's weighted MSE + FFT-over-time terms "
                        "(XR1Config.loss; default: the init checkpoint's)")
    p.add_argument("--grad-accum", type=int, default=1, metavar="K",
                   help="micro-batches per process per step: --batch-size is the global batch, "
                        "cut into processes x K micro-batches of equal size")
    p.add_argument("--shard", choices=("ddp", "fsdp"), default="ddp",
                   help="under torchrun: DDP (a whole model per process) or FSDP (weights, "
                        "gradients and AdamW moments split over processes)")
    p.add_argument("--precision", choices=("auto", "saved", "bf16"), default="auto",
                   help="saved: the init checkpoint's own dtype throughout (xr1-small fp32, the "
                        "paper's presets bf16); bf16: mixed precision, fp32 master weights and "
                        "AdamW moments (auto: bf16 on a GPU, saved on the CPU)")
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto",
                   help="where each process trains (auto: its GPU, LOCAL_RANK, if there is one)")
    p.add_argument("--dist-timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help="under torchrun: a step's collective that waits this long on another "
                        "rank ends the run")
    args = p.parse_args(argv)

    world = init_world(args.dist_timeout, args.device)
    if not world.grouped:
        return _train(args, world)
    who = f"[train rank {world.rank} of {world.size}]"
    announce_sigterm(world)
    try:
        return _train(args, world)
    except RankFailed as e:
        print(f"{who} {e}", file=sys.stderr, flush=True)
        return 1
    except Exception as e:
        print(f"{who} failed: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
        raise
    finally:
        close_world(world)


def _train(args: argparse.Namespace, world) -> int:
    from xr1_policy_node.data.dataset import norm_stats

    from .loop import FineTuner, TrainOptions

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg, make_init = _config_for(args.init, args.seed, out, args.tokenizer, args.image_side)
    # rank 0 builds the cache first; the others then find it
    arrays = load_data(args, cfg) if world.main else None
    world.wait_for_main()
    if arrays is None:
        arrays = load_data(args, cfg)
    episodes = np.arange(len(arrays.instructions))
    n_val = min(args.val_episodes, max(0, len(episodes) - 1))
    val_eps, train_eps = episodes[len(episodes) - n_val:], episodes[: len(episodes) - n_val]
    train_idx, val_idx = arrays.subset(train_eps), arrays.subset(val_eps)
    if args.norm_from_init:
        from xr1_policy_node.model.checkpoint import load_norm_stats

        norm = load_norm_stats(args.init, cfg)
    else:
        norm = norm_stats(arrays.states[train_idx], arrays.actions[train_idx])
    if world.main:
        init = out / "init" if (out / "init" / "config.json").is_file() else make_init(arrays.instructions)
    else:  # what rank 0 made (it has finished before the others got here)
        init = out / "init" if (out / "init" / "config.json").is_file() else Path(args.init)
    overrides = {k: v for k, v in (("prefix_prob", 0.0 if args.no_prefix else None),
                                   ("prefix_noise_std", args.prefix_noise),
                                   ("tau_grid_prob", args.tau_grid),
                                   ("flow_prediction", args.flow_prediction),
                                   ("prefix_source", args.prefix_source),
                                   ("prefix_ease_steps", args.prefix_ease),
                                   ("view_qa_weight", args.view_qa),
                                   ("view_qa_where", args.view_qa_where),
                                   ("view_qa_target", args.view_qa_target),
                                   ("loss", args.loss)) if v is not None}
    if overrides:
        init = (_with_config(init, out / "init_overrides", **overrides) if world.main
                else out / "init_overrides")
    world.wait_for_main()
    device_type = world.device.split(":")[0]
    precision = args.precision if args.precision != "auto" else (
        "bf16" if device_type == "cuda" else "saved")
    opt = TrainOptions(steps=args.steps, batch_size=args.batch_size, lr=args.lr, warmup=args.warmup,
                       seed=args.seed, ckpt_every=args.ckpt_every, val_every=args.val_every,
                       max_minutes=args.max_minutes, threads=args.threads,
                       keep_every=args.keep_every, early_frames=args.early_frames,
                       early_weight=args.early_weight, freeze_embeddings=args.freeze_embeddings,
                       grad_accum=args.grad_accum, shard=args.shard if world.grouped else "none",
                       precision=precision)
    tuner = FineTuner(init, arrays, train_idx, val_idx, norm, out, opt, world)
    if not world.main:
        tuner.run(progress=False)
        return 0
    print(f"[train] {len(train_idx)} train / {len(val_idx)} val samples; model {tuner.model.cfg.name}, "
          f"{sum(t.numel() for t in tuner.model.parameters()):,} parameters; "
          f"prefix training p={tuner.model.cfg.prefix_prob} up to {tuner.model.cfg.max_prefix}; "
          f"{world.size} process(es) on {world.device}, {tuner.engine.shard}, {precision}, "
          f"micro-batches of {tuner.plan.micro}", flush=True)
    last = tuner.run()
    tuner.write_report()
    final = tuner.history[-1] if tuner.history else {}
    summary = {"step": tuner.step, "checkpoint": str(last), "loss": final.get("total"),
               "val_mse": next((h["val_mse"] for h in reversed(tuner.history) if "val_mse" in h), None)}
    if args.export:
        export(last, Path(args.export), out, args.export_noise_scale)
        summary["export"] = args.export
    print(json.dumps(summary), flush=True)
    return 0


def _with_config(init: Path, dst: Path, **fields) -> Path:
    """The init checkpoint copied once to `dst`, its config set to `fields` at every start
    (a resumed run finds the copy and takes this start's flags)."""
    if not (dst / "config.json").is_file():
        shutil.rmtree(dst, ignore_errors=True)  # a copy cut short by a kill
        shutil.copytree(init, dst)
    shutil.copy2(init / "config.json", dst / "config.json")  # no flag of an earlier start stays
    _set_config(dst, **fields)
    return dst


def _set_config(ckpt: Path, **fields) -> None:
    doc = json.loads((ckpt / "config.json").read_text())
    doc["config"].update(fields)
    (ckpt / "config.json").write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def export(last: Path, dst: Path, out: Path, noise_scale: float | None = None) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for name in POLICY_FILES:
        if (last / name).exists():
            shutil.copy2(last / name, dst / name)
    if noise_scale is not None:
        _set_config(dst, noise_scale=float(noise_scale))
    for name in ("loss.png",):
        if (out / name).exists():
            shutil.copy2(out / name, dst / name)


if __name__ == "__main__":
    sys.exit(main())
