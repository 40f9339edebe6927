"""A synthetic Xiaomi-Robotics-1 hub folder, in the layout `hf download` leaves.

    config.json                      model_type "xr1", auto_map -> modeling_xr1 / processing_xr1,
                                     the Qwen3-VL config under vlm_config
    model-0000k-of-00003.safetensors + model.safetensors.index.json (bare release names, bf16)
    processor_config.json            norm_stats for two robot types
    tokenizer.json, tokenizer_config.json
    modeling_xr1.py, processing_xr1.py, configuration_xr1.py   importing any leaves a marker file

The weights are a tiny release-shaped model (release_fixture.release_config: a 4-layer VLM, a
2-layer DiT, 60-dim state and action). `python -m tests.model.hub_fixture OUT_DIR` writes one.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from xr1_policy_node.model.modeling import XR1Model
from xr1_policy_node.model.prompt import bundled_tokenizer_file

from .release_fixture import release_config, release_keys, stats

MARKER = "REMOTE_CODE_EXECUTED"
ROBOT_TYPES = ("xr1_bimanual", "tabletop_arm")
CODE_FILES = ("modeling_xr1.py", "processing_xr1.py", "configuration_xr1.py")


def robot_stats(seed: int) -> dict[str, dict[str, np.ndarray]]:
    """Two robot types' stats, different from each other."""
    return {t: stats(np.random.default_rng(seed + i)) for i, t in enumerate(ROBOT_TYPES)}


def _stats_json(st: dict[str, np.ndarray]) -> dict:
    return {"action": {"mean": st["mean"].round(6).tolist(), "std": st["std"].round(6).tolist()},
            "state": {"q01": st["q01"][0].tolist(), "q99": st["q99"][0].tolist()}}


def make_hub_folder(root: Path, seed: int = 0, shards: int = 3, prefixed: bool = False,
                    marker_dir: Path | None = None) -> tuple[Path, XR1Model, dict]:
    """root/ as the hub folder. Returns it, the model the weights came from, and the stats per
    robot type. `prefixed`: tensor names with the `model.` prefix weight_convert.py writes."""
    cfg = release_config()
    torch.manual_seed(seed)
    model = XR1Model(cfg)
    with torch.no_grad():  # a non-trivial output layer so served chunks are not all ~0
        for p in model.action_expert.action_output_layer.parameters():
            p.normal_(0, 0.2)
    root.mkdir(parents=True, exist_ok=True)
    tensors = {(k if prefixed else k[len("model."):]): v for k, v in release_keys(model).items()}
    tensors.pop("model.vlm.lm_head.weight" if prefixed else "vlm.lm_head.weight")  # tied: not saved
    names = sorted(tensors)
    weight_map, total = {}, 0
    for i in range(shards):
        part = names[i::shards]
        file = f"model-{i + 1:05d}-of-{shards:05d}.safetensors"
        save_file({k: tensors[k].contiguous() for k in part}, str(root / file), metadata={"format": "pt"})
        weight_map.update(dict.fromkeys(part, file))
        total += sum(tensors[k].numel() * 2 for k in part)
    (root / "model.safetensors.index.json").write_text(json.dumps(
        {"metadata": {"total_size": total}, "weight_map": weight_map}, indent=2))
    (root / "config.json").write_text(json.dumps({
        "architectures": ["XR1Model"], "model_type": "xr1", "torch_dtype": "bfloat16",
        "auto_map": {"AutoConfig": "configuration_xr1.XR1Config", "AutoModel": "modeling_xr1.XR1Model",
                     "AutoProcessor": "processing_xr1.XR1Processor"},
        "vlm_config": {"model_type": "qwen3_vl", **cfg.vlm}, "num_steps": 5,
        "action_shape": [30, 60], "state_shape": [1, 60]}, indent=2))
    st = robot_stats(seed)
    (root / "processor_config.json").write_text(json.dumps({
        "processor_class": "XR1Processor", "auto_map": {"AutoProcessor": "processing_xr1.XR1Processor"},
        "norm_stats": {t: _stats_json(s) for t, s in st.items()}}))
    shutil.copy(bundled_tokenizer_file(), root / "tokenizer.json")
    (root / "tokenizer_config.json").write_text(json.dumps(
        {"tokenizer_class": "Qwen2Tokenizer", "processor_class": "XR1Processor",
         "auto_map": {"AutoProcessor": "processing_xr1.XR1Processor"}}))
    marker = (marker_dir or root.parent) / MARKER
    for name in CODE_FILES:  # what trust_remote_code would import
        (root / name).write_text(f"open({str(marker)!r}, 'a').write({name!r} + ' was imported\\n')\n")
    return root, model, st


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m tests.model.hub_fixture OUT_DIR")
    out, _, _ = make_hub_folder(Path(sys.argv[1]))
    print(out)
