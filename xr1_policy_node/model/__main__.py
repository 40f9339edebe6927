"""`python -m xr1_policy_node.model params | init | convert`.

  params                                   parameter counts of every preset (JSON)
  init --preset NAME --seed N --out DIR    a random-initialised checkpoint
  init --vlm-from HF_DIR --out DIR         VLM from a Hugging Face Qwen3-VL folder, DiT fresh
  convert SRC --out DIR [--robot-type T]  Xiaomi-Robotics-1 release weights -> our checkpoint
                                           (SRC: the hub folder, model_states.pt or a run dir)
  info DIR                                 a checkpoint's dims, numerics and source (JSON)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .checkpoint import init_checkpoint
from .param_count import count_parameters
from .presets import PRESETS, get_preset


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m xr1_policy_node.model")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("params", help="parameter counts of every preset (meta device), as JSON")
    p.add_argument("--preset", choices=sorted(PRESETS), action="append",
                   help="only these presets (repeatable)")
    i = sub.add_parser("init", help="write a random-initialised checkpoint, deterministic in --seed")
    i.add_argument("--preset", choices=sorted(PRESETS),
                   help="required without --vlm-from; with it, the DiT's sizes (default xr1-5b)")
    i.add_argument("--seed", type=int, default=0)
    i.add_argument("--vlm-from", type=Path, default=None,
                   help="a Hugging Face Qwen3-VL folder (config.json, safetensors, tokenizer)")
    i.add_argument("--out", type=Path, required=True)
    i.add_argument("--dtype", choices=["float32", "bfloat16", "float16"], default=None,
                   help="override the preset's weight dtype")
    i.add_argument("--force", action="store_true", help="write into a non-empty directory")
    c = sub.add_parser("convert", help="Xiaomi-Robotics-1 release weights -> an xr1 checkpoint")
    c.add_argument("src", type=Path, help="the hub's model folder (hf download), model_states.pt, "
                   "its folder, or a run directory")
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--robot", type=Path, default=None,
                   help="robot YAML with the 60-slot layout (default: xr1_bimanual's release_layout.yaml)")
    c.add_argument("--vlm-config", type=Path, default=None,
                   help="the Qwen3-VL config.json for what tensors cannot tell (default: Qwen3-VL-4B-Instruct's)")
    c.add_argument("--tokenizer", type=Path, default=None,
                   help="folder with tokenizer.json when SRC has none beside it")
    c.add_argument("--robot-type", default=None,
                   help="whose normalisation stats to serve with (the release's robot_type / task_id); "
                   "needed where the source holds several")
    c.add_argument("--stats", type=Path, default=None,
                   help="stats file (JSON, YAML or a run's config.py) where the source has none")
    c.add_argument("--numerics", choices=["release", "xr1"], default="release",
                   help="release (default): integrate in the weights' dtype, std + 1e-6, as the "
                   "release serves; xr1: float32 and the floored std")
    n = sub.add_parser("info", help="a checkpoint's dims, numerics and source, as JSON")
    n.add_argument("ckpt", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "convert":
        return _convert(args)
    if args.cmd == "info":
        from .checkpoint import CheckpointError, checkpoint_info

        try:
            print(json.dumps(checkpoint_info(args.ckpt), indent=2))
        except CheckpointError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        return 0

    if args.cmd == "params":
        names = args.preset or list(PRESETS)
        print(json.dumps({n: count_parameters(get_preset(n)) for n in names}, indent=2))
        return 0
    if args.out.exists() and any(args.out.iterdir()) and not args.force:
        print(f"error: {args.out} is not empty (use --force)", file=sys.stderr)
        return 2
    if args.vlm_from is not None:
        from .checkpoint import CheckpointError
        from .vlm_init import init_from_vlm

        try:
            path = init_from_vlm(args.vlm_from, args.out, get_preset(args.preset or "xr1-5b"), args.seed)
        except CheckpointError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(json.dumps({"checkpoint": str(path), "vlm_from": str(args.vlm_from)}))
        return 0
    if args.preset is None:
        print("error: init needs --preset (or --vlm-from)", file=sys.stderr)
        return 2
    cfg = get_preset(args.preset)
    if args.dtype:
        cfg = cfg.replace(dtype=args.dtype)
    path = init_checkpoint(cfg, args.seed, args.out)
    print(json.dumps({"checkpoint": str(path), "preset": args.preset, "seed": args.seed}))
    return 0


def _convert(args) -> int:
    from tqdm import tqdm

    from .convert import ConvertError, convert, summary

    bar = tqdm(total=0, unit="tensor", desc="convert", disable=None)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    try:
        report = convert(args.src, args.out, robot=args.robot, vlm_config=args.vlm_config,
                         tokenizer=args.tokenizer, progress=progress, robot_type=args.robot_type,
                         stats=args.stats, numerics=args.numerics)
    except ConvertError as e:
        bar.close()
        print(f"error: {e}", file=sys.stderr)
        return 2
    bar.close()
    print(json.dumps(summary(report), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
