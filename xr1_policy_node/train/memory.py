"""GPU memory per process of a training run, computed from a config (not measured).

`python -m xr1_policy_node.train.memory xr1-5b --gpus 8 --micro-batch 4` prints the table
docs/TRAINING.md shows. How each row is computed (bytes per parameter P, per GPU):

  weights   fp32 master weights 4 P (pure bf16, --precision saved of a bf16 preset: 2 P)
  grads     as the weights (under DDP they are views of its all-reduce buckets: no copy)
  AdamW     two moments in the weights' dtype: 8 P (pure bf16: 4 P)
  bf16 copy mixed precision only: the bf16 weights the forward computes with, 2 P; under
            FSDP only the gathered units: the largest layer twice (one prefetched) + the
            root unit (what is in no nn.ModuleList: the embedding, heads, merger)
  FSDP      divides weights, grads and AdamW by the number of GPUs
  activations  saved for the backward, bf16, no activation checkpointing: per token and
            layer of the text model ~ 5h + 2q + 2kv + 4m values (the norms' inputs and
            outputs, q, k, v, the attention output, the SwiGLU's gate, up, product; q and kv
            the heads' widths), of the DiT 9h + 4m, of the vision tower 9h + 2m; the tokens of a sample: 3 views at max_pixels
            (patches of 16: vision tokens, / 4 after the merge: text tokens) + 64 text tokens,
            the DiT chunk_size x flow_samples_per_vlm_pass.
CUDA's own context and the allocator's fragmentation (typically 1-3 GB) are not included.
"""

from __future__ import annotations

import argparse
import json

import torch
from torch import nn

from xr1_policy_node.model.config import XR1Config
from xr1_policy_node.model.modeling import XR1Model
from xr1_policy_node.model.presets import get_preset

GB = 1e9
TEXT_TOKENS = 64  # the prompt's template and a task instruction
VIEWS = 3


def _units(cfg: XR1Config) -> tuple[int, int, int]:
    """(all parameters, the root unit's, the largest layer's) on the meta device."""
    with torch.device("meta"):
        model = XR1Model(cfg)
    in_lists = {id(p) for m in model.modules() if isinstance(m, nn.ModuleList) for p in m.parameters()}
    total = sum(p.numel() for p in model.parameters())
    root = sum(p.numel() for p in model.parameters() if id(p) not in in_lists)
    largest = max(sum(p.numel() for p in layer.parameters())
                  for m in model.modules() if isinstance(m, nn.ModuleList) for layer in m)
    return total, root, largest


def activation_bytes(cfg: XR1Config) -> float:
    """Activations one sample keeps for its backward pass (bf16, see the module docstring)."""
    text, vision = cfg.vlm["text_config"], cfg.vlm["vision_config"]
    patches = VIEWS * cfg.max_pixels / vision["patch_size"] ** 2
    text_tokens = patches / vision["spatial_merge_size"] ** 2 + TEXT_TOKENS
    h, m, d = text["hidden_size"], text["intermediate_size"], text["head_dim"]
    q, kv = text["num_attention_heads"] * d, text["num_key_value_heads"] * d
    per_text = 5 * h + 2 * q + 2 * kv + 4 * m
    hv, mv = vision["hidden_size"], vision["intermediate_size"]
    per_vision = 9 * hv + 2 * mv
    hd, md = cfg.dit.hidden_size, cfg.dit.intermediate_size
    per_dit = 9 * hd + 4 * md
    dit_tokens = cfg.chunk_size * cfg.flow_samples_per_vlm_pass
    values = (text["num_hidden_layers"] * text_tokens * per_text
              + vision["depth"] * patches * per_vision
              + text["num_hidden_layers"] * dit_tokens * per_dit)
    return 2.0 * values


def estimate(cfg: XR1Config, gpus: int, shard: str, precision: str, micro_batch: int) -> dict:
    """GB per GPU by row; shard "ddp" (one process per GPU, or one GPU alone) or "fsdp"."""
    total, root, largest = _units(cfg)
    pure = precision == "saved" and cfg.dtype == "bfloat16"
    w = 2 if pure else 4
    split = gpus if shard == "fsdp" else 1
    rows = {"weights": w * total / split, "grads": w * total / split,
            "adamw": 2 * w * total / split}
    if precision == "bf16":
        rows["bf16_copy"] = 2 * (2 * largest + root) if shard == "fsdp" else 2 * total
    rows["activations"] = micro_batch * activation_bytes(cfg)
    out = {k: round(v / GB, 1) for k, v in rows.items()}
    out["total"] = round(sum(rows.values()) / GB, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m xr1_policy_node.train.memory", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("preset", nargs="?", default="xr1-5b")
    p.add_argument("--gpus", type=int, default=8)
    p.add_argument("--micro-batch", type=int, default=4)
    args = p.parse_args(argv)
    cfg = get_preset(args.preset)
    total, root, largest = _units(cfg)
    cases = {"1 GPU, pure bf16 (--precision saved)": (1, "ddp", "saved"),
             "1 GPU, mixed bf16": (1, "ddp", "bf16"),
             f"{args.gpus} GPUs, DDP, mixed bf16": (args.gpus, "ddp", "bf16"),
             f"{args.gpus} GPUs, FSDP, mixed bf16": (args.gpus, "fsdp", "bf16")}
    print(json.dumps({"preset": args.preset, "parameters": total, "fsdp_root_unit": root,
                      "largest_layer": largest, "micro_batch": args.micro_batch,
                      "activations_per_sample_gb": round(activation_bytes(cfg) / GB, 2),
                      "gb_per_gpu": {name: estimate(cfg, g, s, pr, args.micro_batch)
                                     for name, (g, s, pr) in cases.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
