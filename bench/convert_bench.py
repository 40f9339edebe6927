"""Release-weights converter: wall time and peak memory on a synthetic checkpoint of > 1 GB.

The checkpoint has the release's container and names and the 5B preset's real tensor shapes
(2560-wide Qwen3-VL text, its 151,936-row embedding, 1024-wide DiT), cut to 4 VLM / 4 DiT
layers and 4 vision blocks so it is written in seconds: 1.8 GB in bf16. The conversion runs in a
child process, so its peak RSS is the converter's alone. `python bench/convert_bench.py`.
"""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import torch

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
convert(sys.argv[1], sys.argv[2], vlm_config=sys.argv[3])
wall = time.perf_counter() - t0
peak[0] = max(peak[0], anon())
print(json.dumps({"wall": wall, "peak_anon": peak[0], "base_anon": base}))
"""


def _release_name(k: str) -> str:
    if k.startswith(("model.", "lm_head.")):
        return "model.vlm." + k
    if k.startswith("action_expert.layers."):
        return "model.dit." + k[len("action_expert."):]
    return "model." + k[len("action_expert."):]


def _synthetic(path: Path) -> int:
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
    torch.save({"module": sd}, path)
    size = sum(t.numel() * 2 for t in sd.values())
    (path.parent / "vlm_config.json").write_text(json.dumps({"model_type": "qwen3_vl", **cfg.vlm}))
    return size


def run() -> dict:
    shutil.rmtree(WORK, ignore_errors=True)
    src = WORK / "hub"
    src.mkdir(parents=True)
    t0 = time.perf_counter()
    size = _synthetic(src / "model_states.pt")
    shutil.copy(bundled_tokenizer_file(), src / "tokenizer.json")
    write_s = time.perf_counter() - t0
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(src), str(WORK / "converted"),
                           str(src / "vlm_config.json")], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    child = json.loads(proc.stdout.strip().splitlines()[-1])
    out_bytes = sum(p.stat().st_size for p in (WORK / "converted").glob("*.safetensors"))
    figures = {
        "checkpoint_gb": size / 1e9, "write_synthetic_s": write_s,
        "convert_s": child["wall"], "process_wall_s": wall,
        "convert_gb_per_s": size / 1e9 / child["wall"],
        # peak RSS counts the mmap'd source pages as well (file-backed, reclaimable)
        "peak_rss_gb": peak_kb * 1024 / 1e9 if peak_kb > before else None,
        "peak_rss_over_checkpoint": peak_kb * 1024 / size if peak_kb > before else None,
        "peak_anon_gb": (child["peak_anon"] - child["base_anon"]) / 1e9,
        "peak_anon_over_checkpoint": (child["peak_anon"] - child["base_anon"]) / size,
        "output_gb": out_bytes / 1e9,
    }
    for k, v in figures.items():
        print(f"  {k:28s} {v:.3f}" if isinstance(v, float) else f"  {k:28s} {v}")
    shutil.rmtree(WORK, ignore_errors=True)
    return figures


if __name__ == "__main__":
    run()
