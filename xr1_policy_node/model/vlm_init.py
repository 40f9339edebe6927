"""A policy whose VLM comes from a Hugging Face Qwen3-VL folder, DiT and heads fresh.

    python -m xr1_policy_node.model init --vlm-from DIR --out OUT [--preset xr1-5b] [--seed N]

DIR is what `save_pretrained` writes for `Qwen3VLForConditionalGeneration` (config.json,
model.safetensors or shards + index, tokenizer files): the paper's starting point for
fine-tuning. The VLM's dimensions are the folder's; the DiT's width and heads the preset's,
its layer count the VLM's. The VLM tensors are copied bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open

from .checkpoint import CheckpointError, save_checkpoint
from .config import ConfigError, XR1Config
from .modeling import TORCH_DTYPES, XR1Model
from .norm import NormStats
from .prompt import load_tokenizer

HF_CONFIG = "config.json"


def _vlm_config(folder: Path, base: XR1Config) -> XR1Config:
    path = folder / HF_CONFIG
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{path}: unreadable ({e})") from e
    if raw.get("model_type") != "qwen3_vl":
        raise CheckpointError(f"{path}: model_type {raw.get('model_type')!r}, expected 'qwen3_vl'")
    from transformers import Qwen3VLConfig

    hf = Qwen3VLConfig(**{k: v for k, v in raw.items() if k not in ("architectures", "transformers_version")})
    text, vision = hf.text_config.to_dict(), hf.vision_config.to_dict()
    keep_t = set(base.vlm["text_config"]) | {"rope_parameters"}
    keep_v = set(base.vlm["vision_config"])
    vlm = {"text_config": {k: v for k, v in text.items() if k in keep_t},
           "vision_config": {k: v for k, v in vision.items() if k in keep_v},
           "tie_word_embeddings": bool(raw.get("tie_word_embeddings",
                                               raw["text_config"].get("tie_word_embeddings", False)))}
    for k in ("image_token_id", "video_token_id", "vision_start_token_id", "vision_end_token_id"):
        vlm[k] = getattr(hf, k)
    heads = base.dit.hidden_size // vlm["text_config"]["head_dim"]
    try:
        return base.replace(name=f"{base.name}+{folder.name}", vlm=vlm,
                            dit=dataclasses.replace(base.dit, num_attention_heads=heads, num_layers=0))
    except ConfigError as e:
        raise CheckpointError(f"{path}: {e}") from e


def init_from_vlm(folder: Path | str, out: Path | str, base: XR1Config, seed: int = 0) -> Path:
    folder = Path(folder)
    cfg = _vlm_config(folder, base)
    if not (folder / "tokenizer.json").is_file():
        raise CheckpointError(f"{folder / 'tokenizer.json'}: missing (the VLM's tokenizer is needed)")
    files = sorted(folder.glob("*.safetensors"))
    if not files:
        raise CheckpointError(f"{folder}: no .safetensors weights")
    torch.manual_seed(seed)
    model = XR1Model(cfg).to(TORCH_DTYPES[cfg.dtype])
    ours = model.state_dict()
    seen: set[str] = set()
    for f in files:  # one tensor in memory at a time, copied straight into the model
        try:
            with safe_open(str(f), framework="pt") as h, torch.no_grad():
                for key in h.keys():  # noqa: SIM118 - safe_open API
                    if key not in ours or not (key.startswith("model.") or key == "lm_head.weight"):
                        raise CheckpointError(f"{folder}: tensor {key} is not a Qwen3-VL tensor xr1 knows")
                    t = h.get_tensor(key)
                    if tuple(t.shape) != tuple(ours[key].shape):
                        raise CheckpointError(f"{folder}: tensor {key} has shape {tuple(t.shape)}, "
                                              f"its config.json implies {tuple(ours[key].shape)}")
                    ours[key].copy_(t)  # bit-equal when the dtypes agree (else the preset's dtype)
                    seen.add(key)
        except (SafetensorError, OSError) as e:
            raise CheckpointError(f"{f}: unreadable safetensors ({e})") from e
    missing = [k for k in ours if k.startswith("model.") and k not in seen]
    if missing:
        raise CheckpointError(f"{folder}: {len(missing)} VLM tensors missing: {', '.join(missing[:5])}")
    norm = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    return save_checkpoint(out, model, norm, load_tokenizer(folder / "tokenizer.json"))
