"""Checkpoint directories: JSON + safetensors only, nothing is ever unpickled.

    config.json                      {"format": "xr1-policy", "format_version": 2, "config": {...}}
    model.safetensors                or model-0000i-of-0000n.safetensors + model.safetensors.index.json
    norm_stats.safetensors           state_q01, state_q99 (S,); action_mean, action_std (H, D)
    tokenizer.json (+ tokenizer_config.json)

The action layout table is part of config.json (`config.action_layout`). Every tensor is
checked against the shape the config implies; a problem names the file and the tensor.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file
from transformers import PreTrainedTokenizerFast

from .checkpoint_config import (
    CONFIG_FILE,
    DEFAULT_SHARD_BYTES,
    FORMAT,
    FORMAT_VERSION,
    INDEX_FILE,
    NORM_FILE,
    SOURCE_KEY,
    TOKENIZER_FILE,
    WEIGHTS_FILE,
    CheckpointError,
    load_config,
)
from .config import XR1Config
from .modeling import TORCH_DTYPES, XR1Model
from .norm import NormStats
from .prompt import load_tokenizer


def _state_dict(model: XR1Model) -> dict[str, torch.Tensor]:
    sd = model.state_dict()
    if model.tied:
        sd.pop("lm_head.weight")  # the same tensor as the token embedding
    return {k: v.detach().contiguous() for k, v in sd.items()}


def save_checkpoint(out: Path | str, model: XR1Model, norm: NormStats,
                    tokenizer: PreTrainedTokenizerFast,
                    max_shard_bytes: int = DEFAULT_SHARD_BYTES) -> Path:
    cfg = model.cfg
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    norm.check_shapes(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    (out / CONFIG_FILE).write_text(json.dumps(
        {"format": FORMAT, "format_version": FORMAT_VERSION, "config": cfg.to_dict()},
        indent=2, sort_keys=True) + "\n")
    sd = {k: v.cpu() for k, v in _state_dict(model).items()}
    shards: list[dict[str, torch.Tensor]] = [{}]
    size = 0
    for key in sorted(sd):
        nbytes = sd[key].numel() * sd[key].element_size()
        if shards[-1] and size + nbytes > max_shard_bytes:
            shards.append({})
            size = 0
        shards[-1][key] = sd[key]
        size += nbytes
    for stale in list(out.glob("model*.safetensors")) + [out / INDEX_FILE]:
        stale.unlink(missing_ok=True)
    if len(shards) == 1:
        save_file(shards[0], str(out / WEIGHTS_FILE), metadata={"format": "pt"})
    else:
        weight_map = {}
        for i, shard in enumerate(shards):
            name = f"model-{i + 1:05d}-of-{len(shards):05d}.safetensors"
            save_file(shard, str(out / name), metadata={"format": "pt"})
            weight_map.update({k: name for k in shard})
        total = sum(v.numel() * v.element_size() for v in sd.values())
        (out / INDEX_FILE).write_text(json.dumps(
            {"metadata": {"total_size": total}, "weight_map": weight_map}, indent=2, sort_keys=True) + "\n")
    save_file({k: torch.from_numpy(getattr(norm, k).copy()) for k in NormStats.TENSORS},
              str(out / NORM_FILE))
    tokenizer.save_pretrained(str(out))
    return out


def checkpoint_info(ckpt: Path | str) -> dict:
    """What `model info` prints: the config's headline figures and, for a converted checkpoint,
    its source (robot type, stats, the files and their sha256)."""
    ckpt = Path(ckpt)
    cfg = load_config(ckpt)
    doc = json.loads((ckpt / CONFIG_FILE).read_text())
    weights = sorted(p.name for p in ckpt.glob("model*.safetensors"))
    return {"checkpoint": str(ckpt), "name": cfg.name, "dtype": cfg.dtype,
            "dims": {"vlm_layers": cfg.num_layers, "dit_layers": cfg.dit_layers,
                     "vlm_hidden": cfg.text["hidden_size"], "dit_hidden": cfg.dit.hidden_size,
                     "state": cfg.state_dim, "action": cfg.action_dim, "chunk": cfg.chunk_size},
            "numerics": {"flow_dtype": cfg.flow_dtype, "action_norm": cfg.action_norm,
                         "state_norm": cfg.state_norm, "flow_prediction": cfg.flow_prediction,
                         "noise_scale": cfg.noise_scale},
            "norm_stats": (ckpt / NORM_FILE).is_file(), "weight_files": weights,
            "source": doc.get(SOURCE_KEY)}


def converted_for(ckpt: Path | str) -> str | None:
    """The robot description a converted checkpoint's layout came from (None: not converted)."""
    try:
        source = json.loads((Path(ckpt) / CONFIG_FILE).read_text()).get(SOURCE_KEY)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        return None
    return source.get("robot_description") if isinstance(source, dict) else None


def _open(path: Path):
    if not path.is_file():
        raise CheckpointError(f"{path}: missing")
    try:
        return safe_open(str(path), framework="pt")
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{path}: unreadable or truncated safetensors file ({e})") from e


def _weight_files(ckpt: Path) -> dict[str, list[str]]:
    """file name -> tensor names it must hold (from the index when sharded)."""
    index = ckpt / INDEX_FILE
    if not index.exists():
        return {WEIGHTS_FILE: []}
    try:
        weight_map = json.loads(index.read_text())["weight_map"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise CheckpointError(f"{index}: bad index file ({e})") from e
    files: dict[str, list[str]] = {}
    for key, name in weight_map.items():
        if "/" in name or "\\" in name or name.startswith("."):
            raise CheckpointError(f"{index}: shard name {name!r} for tensor {key} leaves the directory")
        files.setdefault(name, []).append(key)
    return files


def load_weights(ckpt: Path | str, model: XR1Model) -> None:
    """Load and check every tensor; the model's own parameters define the expected shapes."""
    ckpt = Path(ckpt)
    expected = {k: (tuple(v.shape), v.dtype) for k, v in _state_dict(model).items()}
    loaded: dict[str, torch.Tensor] = {}
    where: dict[str, str] = {}
    for name, listed in _weight_files(ckpt).items():
        path = ckpt / name
        with _open(path) as f:
            keys = set(f.keys())
            for key in listed:
                if key not in keys:
                    raise CheckpointError(f"{path}: tensor {key} listed in {INDEX_FILE} is missing")
            for key in sorted(keys):
                if key in loaded:
                    raise CheckpointError(f"{path}: tensor {key} also in {where[key]}")
                if key not in expected:
                    raise CheckpointError(f"{path}: unexpected tensor {key} (not in the model for this config)")
                shape = tuple(f.get_slice(key).get_shape())
                if shape != expected[key][0]:
                    raise CheckpointError(
                        f"{path}: tensor {key} has shape {shape}, the config needs {expected[key][0]}")
                try:
                    loaded[key] = f.get_tensor(key)
                except (SafetensorError, OSError, ValueError) as e:
                    raise CheckpointError(f"{path}: tensor {key} unreadable ({e})") from e
                where[key] = name
    missing = sorted(set(expected) - set(loaded))
    if missing:
        shown = ", ".join(missing[:5]) + (" ..." if len(missing) > 5 else "")
        raise CheckpointError(f"{ckpt / WEIGHTS_FILE}: {len(missing)} tensors missing: {shown}")
    for key, t in loaded.items():
        if not t.is_floating_point():
            raise CheckpointError(f"{ckpt / where[key]}: tensor {key} has dtype {t.dtype}, expected floating point")
        loaded[key] = t.to(expected[key][1])
    model.load_state_dict(loaded, strict=not model.tied, assign=False)
    if model.tied:  # lm_head shares the embedding; everything else must have been set
        model.lm_head.weight = model.model.language_model.embed_tokens.weight


def load_norm_stats(ckpt: Path | str, cfg: XR1Config) -> NormStats:
    path = Path(ckpt) / NORM_FILE
    if not path.is_file() and cfg.state_norm == "release":
        raise CheckpointError(f"{path}: missing: converted from weights without action statistics "
                              "(the hub's base model); fine-tune it, or convert a run directory "
                              "whose config.py carries them")
    want = {"state_q01": (cfg.state_dim,), "state_q99": (cfg.state_dim,),
            "action_mean": (cfg.chunk_size, cfg.action_dim), "action_std": (cfg.chunk_size, cfg.action_dim)}
    with _open(path) as f:
        keys = set(f.keys())
        arrays = {}
        for name in NormStats.TENSORS:
            if name not in keys:
                raise CheckpointError(f"{path}: tensor {name} missing")
            shape = tuple(f.get_slice(name).get_shape())
            if shape != want[name]:
                raise CheckpointError(f"{path}: tensor {name} has shape {shape}, the config needs {want[name]}")
            arrays[name] = f.get_tensor(name).float().numpy()
        extra = sorted(keys - set(NormStats.TENSORS))
        if extra:
            raise CheckpointError(f"{path}: unexpected tensors {extra}")
    try:
        stats = NormStats(**arrays, release_state=cfg.state_norm == "release",
                          release_actions=cfg.action_norm == "release")
        stats.check_shapes(cfg.state_dim, cfg.chunk_size, cfg.action_dim, source=str(path))
    except ValueError as e:
        raise CheckpointError(f"{path}: {e}") from e
    return stats


def load_checkpoint_tokenizer(ckpt: Path | str) -> PreTrainedTokenizerFast:
    path = Path(ckpt) / TOKENIZER_FILE
    if not path.is_file():
        raise CheckpointError(f"{path}: missing (a checkpoint carries its tokenizer)")
    try:
        return load_tokenizer(path)
    except Exception as e:  # the tokenizers library raises its own exception types
        raise CheckpointError(f"{path}: unreadable tokenizer ({e})") from e


def load_checkpoint(ckpt: Path | str, device: str | torch.device = "cpu", dtype: str | None = None
                    ) -> tuple[XR1Model, NormStats, PreTrainedTokenizerFast]:
    ckpt = Path(ckpt)
    if not ckpt.is_dir():
        raise CheckpointError(f"{ckpt}: not a checkpoint directory")
    cfg = load_config(ckpt)
    if dtype is not None:
        cfg = cfg.replace(dtype=dtype)
    norm = load_norm_stats(ckpt, cfg)
    tokenizer = load_checkpoint_tokenizer(ckpt)
    with torch.device(device):
        model = XR1Model(cfg)
    model.to(TORCH_DTYPES[cfg.dtype])
    load_weights(ckpt, model)
    return model.eval(), norm, tokenizer


def init_checkpoint(cfg: XR1Config, seed: int, out: Path | str,
                    max_shard_bytes: int = DEFAULT_SHARD_BYTES, action_std: float = 1.0) -> Path:
    """A random-initialised checkpoint, deterministic in `seed`.

    Norm stats are the identity, except that actions are denormalised with `action_std`: a
    random model's outputs are O(1), so a small std keeps its motion small in SI units.
    """
    torch.manual_seed(seed)
    model = XR1Model(cfg).to(TORCH_DTYPES[cfg.dtype])
    norm = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    if action_std != 1.0:
        norm = dataclasses.replace(norm, action_std=np.full_like(norm.action_std, action_std))
    return save_checkpoint(out, model, norm, load_tokenizer(), max_shard_bytes)

