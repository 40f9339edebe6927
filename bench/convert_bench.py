"""Release-weights converter: wall time and peak memory on a synthetic checkpoint of > 1 GB.

The checkpoint has the release's names and the 5B preset's real tensor shapes (2560-wide
Qwen3-VL text, its 151,936-row embedding, 1024-wide DiT), cut to 4 VLM / 4 DiT layers and 4
vision blocks so it is written in seconds: about 2 GB in bf16. It is written twice, as the hub
folder `hf download` leaves (3 safetensors shards + index + config.json + processor stats) and
as the DeepSpeed `model_states.pt`, and each is converted in a child process, so the peak RSS
is the converter's alone. `python bench/convert_bench.py`.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from xr1_policy_node.model.config import ChoiceConfig, DiTConfig, LayoutEntry  # noqa: E402
from xr1_policy_node.model.modeling import XR1Model  # noqa: E402
from xr1_policy_node.model.presets import xr1_5b  # noqa: E402
from xr1_policy_node.model.prompt import bundled_tokenizer_file  # noqa: E402

WORK = ROOT / "build" / "convert_bench"
# The conversion in a child, with its anonymous memory (what it allocates, not the mmap'd
# source pages, which are page cache the kernel can drop) sampled every 5 ms.
CHILD = """
import json, sys, threading, time
peak = [0]
def anon():
    for line in open('/proc/self/status'):
        if line.startswith('RssAnon:'):
            return int(line.split()[1]) * 1024
def watch():
    while True:
        peak[0] = max(peak[0], anon()); time.sleep(0.005)
threading.Thread(target=watch, daemon=True).start()
base = anon()
from xr1_policy_node.model.convert import convert
t0 = time.perf_counter()
convert(sys.argv[1], sys.argv[2], vlm_config=sys.argv[3] or None, robot_type=sys.argv[4] or None)
wall = time.perf_counter() - t0
peak[0] = max(peak[0], anon())
hwm = next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') if l.startswith('VmHWM:'))
print(json.dumps({"wall": wall, "peak_anon": peak[0], "base_anon": base, "peak_rss": hwm}))
"""


def _release_name(k: str) -> str:
    if k.startswith(("model.", "lm_head.")):
        return "model.vlm." + k
    if k.startswith("action_expert.layers."):
        return "model.dit." + k[len("action_expert."):]
    return "model." + k[len("action_expert."):]


def _synthetic(root: Path) -> int:
    """root/pt/model_states.pt and root/hub/ (the hub folder) of the same tensors; their bytes."""
    base = xr1_5b()
    text = dict(base.vlm["text_config"], num_hidden_layers=4)
    vision = dict(base.vlm["vision_config"], depth=4, deepstack_visual_indexes=[1, 2, 3])
    cfg = base.replace(vlm={**base.vlm, "text_config": text, "vision_config": vision},
                       dit=DiTConfig(hidden_size=1024, intermediate_size=4096, num_attention_heads=8,
                                     num_layers=4),
                       choice=ChoiceConfig(num_candidates=0), state_dim=60, action_dim=60,
                       action_layout=(LayoutEntry("all", 0, 60, "unused", masked=False),))
    with torch.device("meta"):
        shapes = {k: v.shape for k, v in XR1Model(cfg).state_dict().items() if k != "lm_head.weight"}
    gen = torch.Generator().manual_seed(0)
    sd = {_release_name(k): (torch.randn(s, generator=gen) * 0.02).to(torch.bfloat16)
          for k, s in shapes.items()}
    size = sum(t.numel() * 2 for t in sd.values())
    vlm = {"model_type": "qwen3_vl", **cfg.vlm}
    (root / "pt").mkdir(parents=True)
    torch.save({"module": sd}, root / "pt" / "model_states.pt")
    (root / "pt" / "vlm_config.json").write_text(json.dumps(vlm))
    shutil.copy(bundled_tokenizer_file(), root / "pt" / "tokenizer.json")

    hub = root / "hub"
    hub.mkdir()
    names = sorted(sd)
    weight_map, shard, shard_bytes, n = {}, {}, 0, 0

    def flush():
        nonlocal shard, shard_bytes, n
        n += 1
        save_file(shard, str(hub / f"part-{n}.safetensors"))
        weight_map.update(dict.fromkeys(shard, f"part-{n}.safetensors"))
        shard, shard_bytes = {}, 0

    for k in names:  # about 3 shards, named as the hub names them once the count is known
        if shard and shard_bytes + sd[k].numel() * 2 > size // 3 + 1:
            flush()
        shard[k[len("model."):]] = sd[k]
        shard_bytes += sd[k].numel() * 2
    flush()
    final = {f"part-{i}.safetensors": f"model-{i:05d}-of-{n:05d}.safetensors" for i in range(1, n + 1)}
    for old, new in final.items():
        (hub / old).rename(hub / new)
    (hub / "model.safetensors.index.json").write_text(json.dumps(
        {"metadata": {"total_size": size},
         "weight_map": {k[len("model."):] if k.startswith("model.") else k: final[v]
                        for k, v in weight_map.items()}}))
    (hub / "config.json").write_text(json.dumps(
        {"model_type": "xr1", "architectures": ["XR1Model"],
         "auto_map": {"AutoModel": "modeling_xr1.XR1Model"}, "vlm_config": vlm}))
    rng = np.random.default_rng(0)
    entry = {"mean": rng.normal(0, 0.01, (30, 60)).tolist(), "std": rng.uniform(0.01, 0.05, (30, 60)).tolist(),
             "q01": [-1.0] * 60, "q99": [1.0] * 60}
    (hub / "processor_config.json").write_text(json.dumps({"norm_stats": {"bench_robot": entry}}))
    shutil.copy(bundled_tokenizer_file(), hub / "tokenizer.json")
    return size


def _convert(src: Path, out: Path, vlm_config: str, robot_type: str) -> tuple[dict, float]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(src), str(out), vlm_config, robot_type],
                          cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(proc.stdout.strip().splitlines()[-1]), wall


def run() -> dict:
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    t0 = time.perf_counter()
    size = _synthetic(WORK)
    write_s = time.perf_counter() - t0
    figures = {"checkpoint_gb": size / 1e9, "write_synthetic_s": write_s}
    for label, src, vc, rt in (("hub", WORK / "hub", "", "bench_robot"),
                               ("pt", WORK / "pt", str(WORK / "pt" / "vlm_config.json"), "")):
        child, wall = _convert(src, WORK / f"converted_{label}", vc, rt)
        out_bytes = sum(p.stat().st_size for p in (WORK / f"converted_{label}").glob("*.safetensors"))
        figures.update({
            f"{label}_convert_s": child["wall"], f"{label}_process_wall_s": wall,
            f"{label}_convert_gb_per_s": size / 1e9 / child["wall"],
            # peak RSS counts the mmap'd source pages as well (file-backed, reclaimable)
            f"{label}_peak_rss_gb": child["peak_rss"] / 1e9,
            f"{label}_peak_rss_over_checkpoint": child["peak_rss"] / size,
            f"{label}_peak_anon_gb": (child["peak_anon"] - child["base_anon"]) / 1e9,
            f"{label}_peak_anon_over_checkpoint": (child["peak_anon"] - child["base_anon"]) / size,
            f"{label}_output_gb": out_bytes / 1e9,
        })
        shutil.rmtree(WORK / f"converted_{label}", ignore_errors=True)
    for k, v in figures.items():
        print(f"  {k:32s} {v:.3f}" if isinstance(v, float) else f"  {k:32s} {v}")
    shutil.rmtree(WORK, ignore_errors=True)
    return figures


if __name__ == "__main__":
    run()
