"""Resumable training state: optimizer moments, step and history, as safetensors + JSON (no pickle).

A training directory holds `last/` (a loadable policy checkpoint plus `optimizer.safetensors`
and `train_state.json`). It is replaced atomically: written to `last.tmp/`, then swapped in by
renames, so a kill at any moment leaves a complete `last/` (or `last.old/` during the swap).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

OPTIMIZER_FILE = "optimizer.safetensors"
STATE_FILE = "train_state.json"


def optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """Flatten an optimizer state_dict: tensors by `state.<param>.<key>`, the rest as JSON."""
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for key, value in st.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{pid}.{key}"] = value.detach().cpu().contiguous()
            else:
                scalars[f"{pid}.{key}"] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def load_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    state: dict[int, dict] = {}
    for name, value in tensors.items():
        _, pid, key = name.split(".", 2)
        state.setdefault(int(pid), {})[key] = value
    for name, value in meta["scalars"].items():
        pid, key = name.split(".", 1)
        state.setdefault(int(pid), {})[key] = value
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def save_train_state(directory: Path, optimizer: tuple[dict[str, torch.Tensor], dict],
                     trainer_gen: torch.Generator, info: dict) -> None:
    """optimizer: (tensors, meta) of `optimizer_tensors` (gathered first when sharded)."""
    tensors, meta = optimizer
    tensors = dict(tensors)
    tensors["rng.trainer"] = trainer_gen.get_state()
    tensors["rng.torch"] = torch.get_rng_state()
    save_file(tensors, str(directory / OPTIMIZER_FILE))
    doc = {"optimizer": meta, **info}
    (directory / STATE_FILE).write_text(json.dumps(doc, indent=1, default=_json_default))


def read_train_state(directory: Path) -> tuple[dict[str, torch.Tensor], dict]:
    """(optimizer tensors, train_state.json): the step, options, history, batch plan, and the
    optimizer's meta under "optimizer". The RNG states are dropped: every draw of a step is
    seeded from (seed, step) (global_batch.py); directories written before that also hold
    the single-process sampler's state, unused now."""
    tensors = load_file(str(directory / OPTIMIZER_FILE))
    doc = json.loads((directory / STATE_FILE).read_text())
    tensors.pop("rng.trainer", None)
    tensors.pop("rng.torch", None)
    doc.pop("sampler", None)
    return tensors, doc


def _json_default(x: object) -> object:
    if isinstance(x, (np.integer, np.floating)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def swap_in(tmp: Path, final: Path) -> None:
    """Replace `final` by `tmp` so that one complete copy exists at every instant."""
    old = final.with_name(final.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    if old.exists():
        shutil.rmtree(old)


def latest(directory: Path) -> Path | None:
    """The resumable state in a training directory (`last/`, or `last.old/` mid-swap)."""
    for name in ("last", "last.old"):
        p = directory / name
        if (p / STATE_FILE).is_file() and (p / OPTIMIZER_FILE).is_file():
            return p
    return None
