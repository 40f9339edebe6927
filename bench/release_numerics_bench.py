"""The release's serving numerics against ours, on a synthetic hub folder in bf16.

The release integrates the 5 Euler steps in the weights' dtype (bf16) and normalises the
committed prefix as (a - mean) / (std + 1e-6); xr1 integrates in float32 and divides by
max(std, 1e-6). The same tiny release-shaped folder (tests/model/hub_fixture.py) is converted
both ways (`convert --numerics release|xr1`) and served on the same observations, noise and
prefixes; a third run with the weights cast to float32 is the reference both are compared to
(the same bf16 weights' flow, integrated without rounding). Figures are |difference| of the
denormalised chunks, in the action's own units (m, rad), over the unmasked slots.
`python bench/release_numerics_bench.py`.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.model.conftest import make_obs  # noqa: E402
from tests.model.hub_fixture import make_hub_folder  # noqa: E402
from xr1_policy_node.model.convert import convert  # noqa: E402
from xr1_policy_node.model.policy import Policy  # noqa: E402

WORK = ROOT / "build" / "release_numerics_bench"
OBSERVATIONS, SEEDS, PREFIX = 4, 5, 6
INSTRUCTION = "put the red cube in the bin"


def _chunks(policy: Policy, prefixes: list[np.ndarray | None]) -> np.ndarray:
    out = []
    for i in range(OBSERVATIONS):
        obs = make_obs(policy.cfg, 100 + i)
        for seed in range(SEEDS):
            p = prefixes[i * SEEDS + seed] if prefixes else None
            out.append(policy.infer(obs, INSTRUCTION, prefix=p, seed=seed).actions)
    return np.stack(out)


def run() -> dict:
    torch.set_num_threads(1)
    shutil.rmtree(WORK, ignore_errors=True)
    folder, _, _ = make_hub_folder(WORK / "hub", marker_dir=WORK)
    release = convert(folder, WORK / "release", robot_type="xr1_bimanual", numerics="release").out
    ours = convert(folder, WORK / "xr1", robot_type="xr1_bimanual", numerics="xr1").out
    policies = {"release": Policy.from_checkpoint(release), "xr1": Policy.from_checkpoint(ours),
                "float32_reference": Policy.from_checkpoint(ours, dtype="float32")}
    mask = np.array(policies["xr1"].cfg.action_loss_mask)
    figures: dict[str, float] = {}
    for label, with_prefix in (("no_prefix", False), ("prefix6", True)):
        # the prefix: the first 6 actions of a chunk the reference made for that observation
        prefixes = [c[:PREFIX] for c in _chunks(policies["float32_reference"], [])] if with_prefix else []
        got = {name: _chunks(p, prefixes)[..., mask] for name, p in policies.items()}
        ref, scale = got["float32_reference"], np.abs(got["float32_reference"]).mean()
        for a, b in (("release", "xr1"), ("release", "float32_reference"), ("xr1", "float32_reference")):
            d = np.abs(got[a] - got[b])[:, PREFIX:] if with_prefix else np.abs(got[a] - got[b])
            figures[f"{label}_{a}_vs_{b}_mean_abs"] = float(d.mean())
            figures[f"{label}_{a}_vs_{b}_max_abs"] = float(d.max())
        figures[f"{label}_reference_mean_abs_action"] = float(scale)
        del ref
    for k, v in figures.items():
        print(f"  {k:52s} {v:.3g}")
    shutil.rmtree(WORK, ignore_errors=True)
    return figures


if __name__ == "__main__":
    run()
