"""`python -m xr1_policy_node.model params | init --preset NAME --seed N --out DIR`."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .checkpoint import init_checkpoint
from .params import count_parameters
from .presets import PRESETS, get_preset


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m xr1_policy_node.model")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("params", help="parameter counts of every preset (meta device), as JSON")
    p.add_argument("--preset", choices=sorted(PRESETS), action="append",
                   help="only these presets (repeatable)")
    i = sub.add_parser("init", help="write a random-initialised checkpoint, deterministic in --seed")
    i.add_argument("--preset", required=True, choices=sorted(PRESETS))
    i.add_argument("--seed", type=int, required=True)
    i.add_argument("--out", type=Path, required=True)
    i.add_argument("--dtype", choices=["float32", "bfloat16", "float16"], default=None,
                   help="override the preset's weight dtype")
    i.add_argument("--force", action="store_true", help="write into a non-empty directory")
    args = ap.parse_args(argv)

    if args.cmd == "params":
        names = args.preset or list(PRESETS)
        print(json.dumps({n: count_parameters(get_preset(n)) for n in names}, indent=2))
        return 0
    if args.out.exists() and any(args.out.iterdir()) and not args.force:
        print(f"error: {args.out} is not empty (use --force)", file=sys.stderr)
        return 2
    cfg = get_preset(args.preset)
    if args.dtype:
        cfg = cfg.replace(dtype=args.dtype)
    path = init_checkpoint(cfg, args.seed, args.out)
    print(json.dumps({"checkpoint": str(path), "preset": args.preset, "seed": args.seed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
