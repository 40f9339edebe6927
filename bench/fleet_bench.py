"""Fleet scaling (#18 item 4, model level): N robots served by one Policy, batched
(`Policy.infer_batch` of N) vs one-by-one (N sequential `Policy.infer`), side by side in one run.

`tiny` random weights on CPU, one torch thread, 3 cameras 224x224, a different instruction and
committed prefix per robot (None, 3, 5, 2, ... actions), new images every round (no prefix-cache
hits). In each round all N requests fall due at once; a request's latency is from then until its
chunk is ready (one-by-one: robot k also waits for the k - 1 before it). chunks/s = N x rounds /
the time spent. Rounds of both modes are interleaved so machine load hits both alike, and both
use the same seeds: `max_abs_diff` is the parity of the two (float tolerance, not zero).

Figures are printed and returned, never asserted. `python bench/fleet_bench.py`;
XR1_FLEET_ROUNDS (default 30) and XR1_FLEET_BUDGET_S (default 100, stops adding rounds).
On a GPU box (#18's 5B figures): `XR1_FLEET_PRESET=xr1-5b python bench/fleet_bench.py` builds
the preset with random weights in its dtype on CUDA (XR1_FLEET_DEVICE to choose).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.model_bench import _model  # noqa: E402  (seeded, built in the preset dtype)
from xr1_policy_node.model import NormStats, Observation, Policy, get_preset  # noqa: E402
from xr1_policy_node.model.config import XR1Config  # noqa: E402
from xr1_policy_node.model.prompt import Preprocessor, load_tokenizer  # noqa: E402

FLEET = (1, 2, 4, 8)  # 8: past the 1/2/4, to see where the gain flattens
THREADS = 1
INSTRUCTIONS = ["put the red cube in the bin", "go", "pick up the green cube and place it on the left",
                "stack the cups", "open the drawer", "put the blue cube in the bin",
                "push the button", "wipe the table from left to right"]
PREFIX_LENS = [0, 3, 5, 2, 0, 4, 1, 6]
STAGES = ("preprocess", "vlm_prefix", "dit_total")


def _obs(cfg: XR1Config, rng: np.random.Generator) -> Observation:
    return Observation({c: rng.integers(0, 256, (224, 224, 3), dtype=np.uint8) for c in cfg.cameras},
                       rng.uniform(-1, 1, cfg.state_dim).astype(np.float32))


def _policy(cfg: XR1Config, device: str) -> Policy:
    return Policy(_model(cfg, device),
                  NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim),
                  Preprocessor(cfg, load_tokenizer()))


def _pct(xs: list[float], q: float) -> float:
    return round(1000 * float(np.percentile(xs, q)), 2)


def scaling(rounds: int, budget_s: float, fleet=FLEET, preset: str = "tiny",
            device: str = "cpu") -> dict:
    cfg = get_preset(preset)
    policy = _policy(cfg, device)
    rng = np.random.default_rng(0)
    # Two observation sets per fleet size, alternated per round: every request brings new images.
    obs = {(k, n): [_obs(cfg, rng) for _ in range(n)] for k in range(2) for n in fleet}
    prefixes = [None if p == 0 else rng.normal(0, 0.3, (p, cfg.action_dim)).astype(np.float32)
                for p in PREFIX_LENS]
    lat = {(n, m): [] for n in fleet for m in ("seq", "batch")}
    spent = {k: 0.0 for k in lat}
    diff = {n: 0.0 for n in fleet}
    stages = {n: [] for n in fleet}  # the batched pass's own stage timings
    done = 0
    t_start = time.perf_counter()
    for r in range(rounds + 2):  # 2 warm-up rounds
        if r >= 3 and time.perf_counter() - t_start > budget_s:
            break
        for n in fleet:
            o, ins, pre = obs[(r % 2, n)], INSTRUCTIONS[:n], prefixes[:n]
            seeds = [1000 * r + i for i in range(n)]
            got: dict[str, list] = {}
            for mode in (("seq", "batch") if r % 2 else ("batch", "seq")):
                t0 = time.perf_counter()
                if mode == "batch":
                    outs = policy.infer_batch(o, ins, pre, seeds=seeds)
                    ready = [time.perf_counter() - t0] * n
                else:
                    outs, ready = [], []
                    for i in range(n):
                        outs.append(policy.infer(o[i], ins[i], pre[i], seed=seeds[i]))
                        ready.append(time.perf_counter() - t0)
                assert not any(x.prefix_cache_hit for x in outs)
                got[mode] = outs
                if r >= 2:
                    lat[(n, mode)] += ready
                    spent[(n, mode)] += ready[-1]
                    if mode == "batch":
                        stages[n].append(outs[0].timings)
            diff[n] = max(diff[n], max(float(np.abs(a.actions - b.actions).max())
                                       for a, b in zip(got["seq"], got["batch"], strict=True)))
        done = max(0, r - 1)
    out: dict[str, object] = {"rounds": done, "wall_s": round(time.perf_counter() - t_start, 1),
                              "preset": preset, "device": device}
    for n in fleet:
        for mode in ("seq", "batch"):
            xs = lat[(n, mode)]
            out[f"n{n}_{mode}_chunks_per_s"] = round(len(xs) / spent[(n, mode)], 2)
            out[f"n{n}_{mode}_p50_ms"] = _pct(xs, 50)
            out[f"n{n}_{mode}_p99_ms"] = _pct(xs, 99)
        out[f"n{n}_throughput_ratio"] = round(out[f"n{n}_batch_chunks_per_s"] / out[f"n{n}_seq_chunks_per_s"], 2)
        out[f"n{n}_p50_ratio"] = round(out[f"n{n}_seq_p50_ms"] / out[f"n{n}_batch_p50_ms"], 2)
        out[f"n{n}_max_abs_diff"] = diff[n]
        for stage in STAGES:
            out[f"n{n}_batch_{stage}_ms"] = round(1000 * float(np.median([t[stage] for t in stages[n]])), 2)
    return out


def table(res: dict, fleet=FLEET) -> str:
    lines = [f"{res['preset']}, {res['device']}, {THREADS} CPU thread, {res['rounds']} rounds ({res['wall_s']} s); latency from the "
             "moment all N requests are due", "",
             "  N | mode       | chunks/s | p50 ms  | p99 ms  | batched vs one-by-one       | batch stages ms",
             "----|------------|----------|---------|---------|-----------------------------|"
             "-----------------------"]
    for n in fleet:
        for mode, name in (("seq", "one-by-one"), ("batch", "batched")):
            ratio = (f"{res[f'n{n}_throughput_ratio']}x chunks/s, p50 /{res[f'n{n}_p50_ratio']}"
                     if mode == "batch" else "")
            st = ("prep/vlm/dit " + "/".join(f"{res[f'n{n}_batch_{s}_ms']:.0f}" for s in STAGES)
                  if mode == "batch" else "")
            lines.append(f"{n:>3} | {name:<10} | {res[f'n{n}_{mode}_chunks_per_s']:>8} | "
                         f"{res[f'n{n}_{mode}_p50_ms']:>7} | {res[f'n{n}_{mode}_p99_ms']:>7} | "
                         f"{ratio:<27} | {st}".rstrip())
    gains = [f"{a}->{b}: x{res[f'n{b}_batch_chunks_per_s'] / res[f'n{a}_batch_chunks_per_s']:.2f}"
             for a, b in zip(fleet, fleet[1:], strict=False)]
    lines += ["", "batched chunks/s gain per doubling of N: " + ", ".join(gains),
              "max |batched - one-by-one| (same seeds): "
              + ", ".join(f"N={n}: {res[f'n{n}_max_abs_diff']:.1e}" for n in fleet)]
    return "\n".join(lines)


def run() -> dict:
    torch.set_num_threads(THREADS)
    device = os.environ.get("XR1_FLEET_DEVICE", "cuda" if torch.cuda.is_available() else "cpu")
    res = scaling(int(os.environ.get("XR1_FLEET_ROUNDS", "30")),
                  float(os.environ.get("XR1_FLEET_BUDGET_S", "100")),
                  preset=os.environ.get("XR1_FLEET_PRESET", "tiny"), device=device)
    res["cpu_threads"] = THREADS
    print(table(res))
    return res


if __name__ == "__main__":
    run()
