"""Model latency: per stage for `tiny` on CPU with 1/2/3 cameras, cached prefix vs a VLM pass at
every Euler step, DiT step time vs cache length; on a GPU also `xr1-5b` random weights in bf16.

Figures are printed and returned, never asserted. `python bench/model_bench.py`.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from xr1_policy_node.model import NormStats, Observation, Policy, get_preset  # noqa: E402
from xr1_policy_node.model.config import CAMERAS, XR1Config  # noqa: E402
from xr1_policy_node.model.modeling import TORCH_DTYPES, Prefix, XR1Model  # noqa: E402
from xr1_policy_node.model.prompt import Preprocessor, load_tokenizer  # noqa: E402

CAMS = CAMERAS  # ego, left_wrist, right_wrist (the camera table)
REPEATS = 12
THREADS = 1  # the shared 2-core CI box: one intra-op thread is the stable setting (see tests)


def _obs(cfg: XR1Config, seed: int, side: int = 224) -> Observation:
    rng = np.random.default_rng(seed)
    return Observation({c: rng.integers(0, 256, (side, side, 3), dtype=np.uint8) for c in cfg.cameras},
                       rng.uniform(-1, 1, cfg.state_dim).astype(np.float32))


def _model(cfg: XR1Config, device: str) -> XR1Model:
    torch.manual_seed(0)
    old = torch.get_default_dtype()
    torch.set_default_dtype(TORCH_DTYPES[cfg.dtype])  # build big models directly in bf16
    try:
        with torch.device(device):
            model = XR1Model(cfg)
    finally:
        torch.set_default_dtype(old)
    return model.eval()


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def _median_ms(xs: list[float]) -> float:
    return round(1000 * statistics.median(xs), 3)


def stages(cfg: XR1Config, device: str, repeats: int = REPEATS, side: int = 224) -> dict[str, float]:
    """Median per-stage times of Policy.infer (alternating observations: no prefix cache hits)."""
    model = _model(cfg, device)
    policy = Policy(model, NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim),
                    Preprocessor(cfg, load_tokenizer()))
    obs = [_obs(cfg, 0, side), _obs(cfg, 1, side)]
    for i in range(4):  # even: the first measured call is not a prefix-cache hit
        policy.infer(obs[i % 2], "pick up the red cube")
    outs = [policy.infer(obs[i % 2], "pick up the red cube") for i in range(repeats)]
    assert not any(o.prefix_cache_hit for o in outs)
    runs = [o.timings for o in outs]
    steps = [statistics.mean(r[f"euler_step_{i}"] for i in range(cfg.num_steps)) for r in runs]
    return {
        "preprocess_ms": _median_ms([r["preprocess"] for r in runs]),
        "vlm_prefix_ms": _median_ms([r["vlm_prefix"] for r in runs]),
        "euler_step_ms": _median_ms(steps),
        "dit_total_ms": _median_ms([r["dit_total"] for r in runs]),
        "total_ms": _median_ms([r["total"] for r in runs]),
        "total_min_ms": round(1000 * min(r["total"] for r in runs), 3),
        "prefix_tokens": int(policy.pre.batch([(obs[0].images, "go")]).input_ids.shape[1]),
    }


@torch.no_grad()
def cached_vs_recompute(cfg: XR1Config, device: str, repeats: int = REPEATS,
                        compiled: bool = False) -> dict[str, float]:
    """Prefix + 5 steps: eager (every step a DiT pass from scratch), the fast path (positions,
    masks and the 5 adaLN inputs once), optionally compiled, and a VLM pass at every step."""
    model = _model(cfg, device)
    pre = Preprocessor(cfg, load_tokenizer())
    obs = _obs(cfg, 2)
    inputs = pre.batch([(obs.images, "open the drawer")]).to(device, model.dtype)
    state = torch.from_numpy(obs.state)[None].to(device)
    noise = torch.randn(1, cfg.chunk_size, cfg.action_dim, device=device)
    times: dict[str, list[float]] = {"cached": [], "cached_eager": [], "recompute": []}
    if compiled:
        fast = _model(cfg, device)
        fast.load_state_dict(model.state_dict())
        fast.compile_dit(dynamic=False, mode="max-autotune-no-cudagraphs")
        times["cached_compiled"] = []
    for i in range(repeats + 2):  # interleaved, so machine load hits both alike
        for name in times:
            _sync(device)
            t = time.perf_counter()
            (fast if name == "cached_compiled" else model).sample(
                inputs, state, noise, recompute_prefix=name == "recompute", fast=name != "cached_eager")
            _sync(device)
            if i >= 2:
                times[name].append(time.perf_counter() - t)
    out = {}
    for name, xs in times.items():
        out[f"{name}_ms"] = _median_ms(xs)
        out[f"{name}_min_ms"] = round(1000 * min(xs), 3)
    out["eager_over_fast"] = round(out["cached_eager_ms"] / out["cached_ms"], 2)
    out["recompute_over_cached"] = round(out["recompute_ms"] / out["cached_ms"], 2)
    out["recompute_over_cached_min"] = round(out["recompute_min_ms"] / out["cached_min_ms"], 2)
    return out


@torch.no_grad()
def dit_step_vs_cache_length(cfg: XR1Config, device: str, lengths=(64, 256, 1024, 4096),
                             repeats: int = 20) -> dict[str, float]:
    """One velocity evaluation against a synthetic context of L cached tokens."""
    model = _model(cfg, device)
    text = model.model.config.text_config
    gen = torch.Generator(device=device).manual_seed(0)
    state = torch.zeros(1, cfg.state_dim, device=device)
    x = torch.randn(1, cfg.chunk_size, cfg.action_dim, device=device)
    tau = torch.full((1,), 0.4, device=device)
    out = {}
    for length in lengths:
        shape = (1, text.num_key_value_heads, length, text.head_dim)
        kv = tuple((torch.randn(shape, generator=gen, device=device, dtype=model.dtype),
                    torch.randn(shape, generator=gen, device=device, dtype=model.dtype))
                   for _ in range(text.num_hidden_layers))
        prefix = Prefix(kv, None, torch.tensor([length], device=device), None, None)
        times = []
        for i in range(repeats + 3):
            _sync(device)
            t = time.perf_counter()
            model.velocity(prefix, state, x, tau)
            _sync(device)
            if i >= 3:
                times.append(time.perf_counter() - t)
        out[f"L{length}_ms"] = _median_ms(times)
        out[f"L{length}_min_ms"] = round(1000 * min(times), 3)
    return out


def run() -> dict:
    results: dict[str, object] = {}
    torch.set_num_threads(THREADS)
    results["cpu_threads"] = THREADS
    tiny = get_preset("tiny")
    for n in (1, 2, 3):
        cfg = tiny.replace(cameras=CAMS[:n])
        results[f"tiny_cpu_{n}cam"] = stages(cfg, "cpu")
        results[f"tiny_cpu_{n}cam_cache"] = cached_vs_recompute(cfg, "cpu")
    results["tiny_cpu_dit_step_vs_cache_len"] = dit_step_vs_cache_length(tiny, "cpu")
    if torch.cuda.is_available():
        results["gpu"] = torch.cuda.get_device_name(0)
        big = get_preset("xr1-5b")  # random weights, bf16, 3 cameras 224x224 (49 tokens each)
        results["xr1_5b_gpu_3cam"] = stages(big, "cuda", repeats=20)
        results["xr1_5b_gpu_3cam_cache"] = cached_vs_recompute(big, "cuda", repeats=10, compiled=True)
        results["xr1_5b_gpu_dit_step_vs_cache_len"] = dit_step_vs_cache_length(big, "cuda")
        results["xr1_5b_gpu_3cam_400x400"] = stages(big, "cuda", repeats=20, side=400)
    else:
        results["gpu"] = None  # the xr1-5b bf16 figures need a CUDA device
    for key, value in results.items():
        print(f"{key}: {value}")
    for n in (1, 2, 3):
        c = results[f"tiny_cpu_{n}cam_cache"]
        print(f"tiny CPU {n} cam: cached {c['cached_ms']} ms vs recompute {c['recompute_ms']} ms "
              f"-> {c['recompute_over_cached']}x (min/min {c['recompute_over_cached_min']}x; goal >= 3x at 3 cameras)")
    if "xr1_5b_gpu_3cam" in results:
        print(f"xr1-5b on {results['gpu']}: prefix + 5 steps {results['xr1_5b_gpu_3cam']['total_ms']} ms "
              "(goal <= 25 ms)")
    return results


if __name__ == "__main__":
    run()
