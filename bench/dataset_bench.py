"""Training data that does not have to fit in memory: a cache streamed to disk episode by episode
(xr1_policy_node/data/dataset.py: CacheWriter), read lazily, against the same data as arrays.

A synthetic cache of XR1_DATASET_BENCH_GB (default 4; set it above the machine's RAM to show a
dataset that cannot be held as arrays) of three 224 x 224 views per sample, 100 samples an
episode, is written; then, each in a child process so its memory is its own:
  * memmap: the trainer's access (random batches of 16 rows indexed from the memory-mapped
    views), samples/s and memory;
  * dataloader: the same through torch's DataLoader with 2 worker processes (SampleDataset);
  * arrays: the whole cache read into memory first (today's in-memory path), only where it
    fits in half the RAM.
Memory: peak RSS (VmHWM) and its private part (RssAnon); the mapped file's pages are page
cache, counted in RSS while touched, dropped by the kernel under pressure.
`python bench/dataset_bench.py`.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from xr1_policy_node.data.dataset import CacheWriter  # noqa: E402

WORK = ROOT / "build" / "dataset_bench"
SIDE, VIEWS, PER_EPISODE, H, D, S = 224, ("ego", "left_wrist", "right_wrist"), 100, 30, 19, 32
SAMPLE_BYTES = len(VIEWS) * SIDE * SIDE * 3 + (2 * H * D + S + 1) * 4

CHILD = r"""
import json, sys, time
import numpy as np
mode, path, batches = sys.argv[1], sys.argv[2], int(sys.argv[3])
from xr1_policy_node.data.dataset import SampleDataset, load_cache
def mem():
    out = {}
    for line in open('/proc/self/status'):
        k, v = line.split(':', 1)
        if k in ('VmHWM', 'RssAnon', 'RssFile'):
            out[k] = int(v.split()[0]) * 1024
    return out
arrays, _ = load_cache(path)
n = len(arrays)
rng = np.random.default_rng(0)
if mode == 'arrays':
    arrays.images = {k: np.array(v) for k, v in arrays.images.items()}
    arrays.committed = np.array(arrays.committed)
t0 = time.perf_counter()
if mode == 'dataloader':
    import torch
    from torch.utils.data import DataLoader, RandomSampler
    loader = DataLoader(SampleDataset(arrays), batch_size=16, num_workers=2,
                        sampler=RandomSampler(range(n), num_samples=16 * batches,
                                              generator=torch.Generator().manual_seed(0)))
    seen = 0
    for batch in loader:
        seen += int(batch['state'].shape[0])
else:
    seen = 0
    for _ in range(batches):
        idx = np.sort(rng.integers(0, n, 16))
        views = {k: v[idx] for k, v in arrays.images.items()}
        s, a = arrays.states[idx], arrays.actions[idx]
        seen += len(idx)
wall = time.perf_counter() - t0
print(json.dumps({"samples": seen, "wall": wall, **mem()}))
"""


def _synthesise(out: Path, gb: float) -> tuple[int, float]:
    episodes = max(1, int(gb * 1e9 / SAMPLE_BYTES / PER_EPISODE))
    w = CacheWriter(None, out)
    rng = np.random.default_rng(0)
    block = rng.integers(0, 256, (PER_EPISODE, SIDE, SIDE, 3), dtype=np.uint8)
    t0 = time.perf_counter()
    for ep in range(episodes):
        images = {v: block ^ np.uint8((ep + i) % 256) for i, v in enumerate(VIEWS)}
        w.add_arrays(images, np.full((PER_EPISODE, S), ep, np.float32),
                     np.zeros((PER_EPISODE, H, D), np.float32), np.full((PER_EPISODE, H, D), np.nan, np.float32),
                     np.ones(D, bool), f"episode {ep}", f"synthetic/{ep}", 30.0)
    w.finish({"synthetic": True})
    return episodes * PER_EPISODE, time.perf_counter() - t0


def _ram() -> int:
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def _child(mode: str, batches: int) -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, mode, str(WORK / "cache"), str(batches)], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run() -> dict:
    gb = float(os.environ.get("XR1_DATASET_BENCH_GB", "4"))
    shutil.rmtree(WORK, ignore_errors=True)
    samples, write_s = _synthesise(WORK / "cache", gb)
    size = sum(f.stat().st_size for f in (WORK / "cache").glob("*.raw"))
    figures: dict[str, float | None] = {"dataset_gb": size / 1e9, "ram_gb": _ram() / 1e9, "samples": samples,
                                        "write_s": write_s, "write_gb_per_s": size / 1e9 / write_s}
    batches = 200
    for mode in ("memmap", "dataloader", "arrays"):
        if mode == "arrays" and size > _ram() / 2:
            figures["arrays_samples_per_s"] = None  # would need the whole dataset in memory
            figures["arrays_needs_gb"] = size / 1e9
            continue
        r = _child(mode, batches)
        figures.update({f"{mode}_samples_per_s": r["samples"] / r["wall"],
                        f"{mode}_peak_rss_gb": r["VmHWM"] / 1e9,
                        f"{mode}_rss_anon_gb": r["RssAnon"] / 1e9,
                        f"{mode}_peak_rss_over_dataset": r["VmHWM"] / size})
    if figures.get("arrays_samples_per_s"):
        figures["memmap_over_arrays_samples_per_s"] = figures["memmap_samples_per_s"] / figures["arrays_samples_per_s"]
    for k, v in figures.items():
        print(f"  {k:36s} {v:.3f}" if isinstance(v, float) else f"  {k:36s} {v}")
    shutil.rmtree(WORK, ignore_errors=True)
    return figures


if __name__ == "__main__":
    run()
