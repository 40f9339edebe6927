"""What Qwen3's tokenizer costs xr1-small (#15): size on disk and inference time, side by side.

The committed checkpoint (Qwen3's 151,936-token vocabulary) against the same preset with the
earlier word-level vocabulary of the task's phrasings (random weights: only the shapes matter
for time). Each call gets a new observation, so the VLM prefix is never served from cache.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
INSTRUCTION = "pick up the red cube and drop it in the bin"


def _size_mb(ckpt: Path, name: str) -> float:
    return (ckpt / name).stat().st_size / 1e6


def run(calls: int = 60) -> dict:
    import torch

    from sim_bridge.task import COLORS, PHRASINGS
    from xr1_policy_node.model import Observation, Policy
    from xr1_policy_node.train.preset import init_small_checkpoint

    torch.set_num_threads(1)
    committed = ROOT / "checkpoints/xr1-small"
    with tempfile.TemporaryDirectory() as tmp:
        words = init_small_checkpoint(Path(tmp) / "words", seed=0, tokenizer="words",
                                      instructions=[p.format(c=c) for p in PHRASINGS["all"]
                                                    for c in COLORS])
        ckpts = {"qwen3": committed, "words": Path(words)}
        pols = {k: Policy.from_checkpoint(v) for k, v in ckpts.items()}
        rng = np.random.default_rng(0)
        obs = [Observation({c: rng.integers(0, 255, (224, 224, 3), dtype=np.uint8)
                            for c in ("ego", "left_wrist", "right_wrist")}, np.zeros(38))
               for _ in range(2)]
        times: dict[str, list[float]] = {k: [] for k in pols}
        for p in pols.values():  # warm-up
            for o in obs:
                p.infer(o, INSTRUCTION)
        for i in range(calls):  # interleaved, so load drifts hit both alike
            for k, p in pols.items():
                t = time.perf_counter()
                p.infer(obs[i % 2], INSTRUCTION)
                times[k].append(time.perf_counter() - t)
        figures = {}
        for k, p in pols.items():
            figures[k] = {
                "vocab": int(p.cfg.vlm["text_config"]["vocab_size"]),
                "parameters": sum(t.numel() for t in p.model.parameters()),
                "model_mb": _size_mb(ckpts[k], "model.safetensors"),
                "tokenizer_mb": _size_mb(ckpts[k], "tokenizer.json"),
                "instruction_tokens": len(p.pre.tok(INSTRUCTION)["input_ids"]),
                "infer_p50_ms": 1e3 * float(np.median(times[k])),
                "infer_p90_ms": 1e3 * float(np.percentile(times[k], 90)),
            }
    q, w = figures["qwen3"], figures["words"]
    for k, f in figures.items():
        print(f"{k:6s} vocab {f['vocab']:7d}  params {f['parameters'] / 1e6:5.2f} M  "
              f"model {f['model_mb']:5.1f} MB  tokenizer {f['tokenizer_mb']:5.2f} MB  "
              f"tokens {f['instruction_tokens']:2d}  infer p50 {f['infer_p50_ms']:.1f} ms "
              f"p90 {f['infer_p90_ms']:.1f} ms")
    figures["infer_p50_ratio_qwen3_over_words"] = q["infer_p50_ms"] / w["infer_p50_ms"]
    figures["model_size_ratio"] = q["model_mb"] / w["model_mb"]
    print(f"qwen3 / words: infer p50 {figures['infer_p50_ratio_qwen3_over_words']:.2f}x, "
          f"model size {figures['model_size_ratio']:.1f}x")
    return figures


if __name__ == "__main__":
    run()
