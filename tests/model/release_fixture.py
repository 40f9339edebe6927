"""A synthetic Xiaomi-Robotics-1 release checkpoint, in the release's exact container and names.

Tiny dims, a VLM (4 layers) deeper than the DiT (2), the 60-dim state and action, bf16, every key
prefixed `model.` inside {"module": ...}, the training-only Choice heads included, and a run
directory's config.py whose stats are literals and whose execution would leave a marker file.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch

from xr1_policy_node.model.config import ChoiceConfig, DiTConfig, LayoutEntry
from xr1_policy_node.model.modeling import XR1Model
from xr1_policy_node.model.presets import tiny
from xr1_policy_node.model.prompt import bundled_tokenizer_file

H, D, S = 30, 60, 60
MARKER = "EXECUTED_MARKER"


def release_config():
    return tiny().replace(
        dit=DiTConfig(hidden_size=32, intermediate_size=128, num_attention_heads=2, num_layers=2,
                      time_freq_dim=32),
        choice=ChoiceConfig(num_candidates=0), state_dim=S, action_dim=D,
        action_layout=(LayoutEntry("all", 0, D, "unused", masked=False),), state_norm="release")


def release_keys(model: XR1Model) -> dict[str, torch.Tensor]:
    """Our tensors under the release's names (the converter's map, inverted by hand)."""
    out = {}
    for k, v in model.state_dict().items():
        if k.startswith("model."):
            rk = "vlm." + k
        elif k == "lm_head.weight":
            rk = "vlm.lm_head.weight"
        elif k.startswith("action_expert.layers."):
            rk = "dit." + k[len("action_expert."):]
        elif k.startswith("action_expert."):
            rk = k[len("action_expert."):]
        else:
            raise AssertionError(k)
        out["model." + rk] = v.detach().to(torch.bfloat16).clone()
    vh = model.cfg.text["hidden_size"]
    g = torch.Generator().manual_seed(3)
    for name, shape in (("state_projector_choice.layers.0.weight", (vh, S)),
                        ("state_projector_choice.layers.2.weight", (vh, vh)),
                        ("action_projector_choice.0.layers.0.weight", (vh, vh)),
                        ("action_projector_choice.1.layers.0.weight", (D * 5, vh)),
                        ("score_projector_choice.1.layers.0.weight", (5, vh))):
        out["model." + name] = torch.randn(shape, generator=g).to(torch.bfloat16)
    return out


def stats(rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {"mean": rng.normal(0, 0.01, (H, D)), "std": rng.uniform(0.01, 0.05, (H, D)),
            "q01": np.concatenate([-np.ones(16), np.zeros(S - 16)])[None],
            "q99": np.concatenate([np.ones(16), np.zeros(S - 16)])[None]}


def config_py(st: dict[str, np.ndarray], marker: Path) -> str:
    lists = {k: json.dumps(np.round(v, 6).tolist()) for k, v in st.items()}
    return (
        "import os\n"
        f"open({str(marker)!r}, 'w').write('config.py was executed')\n"
        "model = dict(type='xr1', freq_coefficient=1.0)\n"
        f"mean = {lists['mean']}\n"
        "data = dict(params=dict(train_datasets=dict(\n"
        f"    mean=mean, std={lists['std']},\n"
        f"    q01={lists['q01']}, q99={lists['q99']})))\n"
        "optim = dict(lr=os.environ.get('LR', 1e-4))\n"  # not a literal: never needed, never run
    )


def vlm_config_json(cfg) -> dict:
    return {"model_type": "qwen3_vl", **cfg.vlm}


def make_release_run(root: Path, seed: int = 0) -> tuple[Path, XR1Model, dict[str, np.ndarray]]:
    """root/run: config.py + last.ckpt/checkpoint/mp_rank_00_model_states.pt + tokenizer.json,
    root/vlm_config.json. Returns the run dir, the model the weights came from and the stats."""
    cfg = release_config()
    torch.manual_seed(seed)
    model = XR1Model(cfg)
    with torch.no_grad():  # a non-trivial output layer so served chunks are not all ~0
        for p in model.action_expert.action_output_layer.parameters():
            p.normal_(0, 0.2)
    run = root / "run"
    (run / "last.ckpt/checkpoint").mkdir(parents=True)
    torch.save({"module": release_keys(model)}, run / "last.ckpt/checkpoint/mp_rank_00_model_states.pt")
    st = stats(np.random.default_rng(seed))
    (run / "config.py").write_text(config_py(st, root / MARKER))
    shutil.copy(bundled_tokenizer_file(), run / "tokenizer.json")
    (root / "vlm_config.json").write_text(json.dumps(vlm_config_json(cfg)))
    return run, model, st
