"""Episodes -> flat training arrays at the policy's input size, a cache on disk, norm stats.

Views are resized once here with the same function the model's image processor applies
(smart_resize to a multiple of 32 within [min_pixels, max_pixels], PIL bicubic), so the
processor's own resize is then the identity and training sees what inference sees.
The cache is raw arrays (memory-mapped on load) plus a JSON index that names their dtypes and
shapes: no pickle. It is written episode by episode (CacheWriter), so building it holds one
recording in memory, and training reads only the rows of each batch: a dataset larger than
memory trains (bench/dataset_bench.py measures it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from xr1_policy_node.model.config import XR1Config
from xr1_policy_node.model.norm import NormStats

from .reader import DatasetError, Demos, Episode, ReaderOptions, iter_episodes, no_usable

CACHE_VERSION = 3  # 2: the committed continuations; 3: raw arrays streamed episode by episode
MIN_STATE_SPAN = 1e-3  # a state dim that barely moves gets a unit span, not a 1e-6 one


@dataclass
class SampleArrays:
    """N samples; `episode` indexes `instructions`/`sources` (one per recording)."""

    images: dict[str, np.ndarray]  # cam -> (N, h, w, 3) uint8 at the model's input size
    states: np.ndarray  # (N, S) float32
    actions: np.ndarray  # (N, H, D) float32
    action_mask: np.ndarray  # (D,) bool
    episode: np.ndarray  # (N,) int32
    instructions: list[str]  # per episode
    sources: list[str]  # per episode: the bag it came from
    # (N, H, D) float32: the chunk being executed at each sample's frame, relative to its state
    # (data/committed.py); NaN rows where none was
    committed: np.ndarray | None = None
    # actions per second of the recorded chunks (1 / their step_dt; 0: unknown or mixed):
    # the trainer writes it into the checkpoint's config (XR1Config.action_rate_hz)
    action_rate_hz: float = 0.0

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def subset(self, episodes: np.ndarray) -> np.ndarray:
        """Sample indices belonging to the given episodes."""
        return np.flatnonzero(np.isin(self.episode, episodes))


def input_size(cfg: XR1Config, height: int, width: int) -> tuple[int, int]:
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import smart_resize

    vision = cfg.vlm["vision_config"]
    factor = int(vision.get("patch_size", 16)) * int(vision.get("spatial_merge_size", 2))
    return smart_resize(height, width, factor=factor, min_pixels=cfg.min_pixels,
                        max_pixels=cfg.max_pixels)


def resize_views(images: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(N, H, W, 3) uint8 -> (N, h, w, 3), PIL bicubic like the image processor."""
    h, w = size
    if images.shape[1:3] == (h, w):
        return images
    return np.stack([np.asarray(Image.fromarray(im).resize((w, h), Image.BICUBIC)) for im in images])


def episode_views(e: Episode, cfg: XR1Config) -> dict[str, np.ndarray]:
    """One recording's views at the model's input size, after checking its dims fit the config."""
    s, h, d = e.states.shape[1], e.actions.shape[1], e.actions.shape[2]
    if (s, h, d) != (cfg.state_dim, cfg.chunk_size, cfg.action_dim):
        raise DatasetError(
            f"{e.path}: state dim {s}, horizon {h}, action dim {d}; the model config needs "
            f"state_dim {cfg.state_dim}, chunk_size {cfg.chunk_size}, action_dim {cfg.action_dim}")
    return {cam: resize_views(e.images[cam], input_size(cfg, *e.images[cam].shape[1:3]))
            for cam in cfg.cameras}


def build_arrays(demos: Demos, cfg: XR1Config) -> SampleArrays:
    """Arrays of episodes already in memory (small sets; see `arrays_from_bags` for many)."""
    builder = _Builder(cfg)
    for e in demos.episodes:
        builder.add(e)
    return builder.finish()


def arrays_from_bags(paths: list, cfg: XR1Config, opt: ReaderOptions | None = None,
                     progress: bool = False, cache: Path | str | None = None,
                     cache_meta: dict | None = None) -> tuple[SampleArrays, dict[str, str]]:
    """Read bag by bag, resizing views at once. With `cache`, each episode is appended to the
    cache on disk as it is read and the result is memory-mapped from there (any size); without,
    the arrays are built in memory. Returns the arrays and the skipped bags with their reasons."""
    builder = _Builder(cfg) if cache is None else CacheWriter(cfg, cache)
    skipped: dict[str, str] = {}
    for bag, episode, reason in iter_episodes(paths, opt=opt, progress=progress):
        if episode is None:
            skipped[str(bag)] = reason
        else:
            builder.add(episode)
    if not builder.count:
        raise no_usable(skipped, paths)
    if cache is None:
        return builder.finish(), skipped
    builder.finish({**(cache_meta or {}), "skipped": skipped})
    return load_cache(cache)[0], skipped


class _Builder:
    def __init__(self, cfg: XR1Config) -> None:
        self.cfg = cfg
        self.images: dict[str, list[np.ndarray]] = {cam: [] for cam in cfg.cameras}
        self.states, self.actions, self.episode, self.masks, self.committed = [], [], [], [], []
        self.instructions: list[str] = []
        self.sources: list[str] = []
        self.rates: set[float] = set()

    @property
    def count(self) -> int:
        return len(self.instructions)

    def add(self, e: Episode) -> None:
        for cam, im in episode_views(e, self.cfg).items():
            self.images[cam].append(im)
        self.states.append(e.states)
        self.actions.append(e.actions)
        self.committed.append(np.full(e.actions.shape, np.nan, np.float32) if e.committed is None
                              else e.committed.astype(np.float32))
        self.episode.append(np.full(len(e), self.count, np.int32))
        self.masks.append(e.action_mask)
        self.instructions.append(e.instruction)
        self.sources.append(str(e.path))
        if e.step_dt > 0:
            self.rates.add(round(1.0 / e.step_dt, 6))

    def finish(self) -> SampleArrays:
        images = {}
        for cam, parts in self.images.items():
            shapes = {p.shape[1:] for p in parts}
            if len(shapes) != 1:
                raise DatasetError(f"view {cam!r} has different sizes across recordings: {sorted(shapes)}")
            images[cam] = np.concatenate(parts)
        return SampleArrays(
            images=images,
            states=np.concatenate(self.states).astype(np.float32),
            actions=np.concatenate(self.actions).astype(np.float32),
            action_mask=np.logical_and.reduce(self.masks),
            episode=np.concatenate(self.episode),
            instructions=self.instructions, sources=self.sources,
            committed=np.concatenate(self.committed),
            action_rate_hz=self.rates.pop() if len(self.rates) == 1 else 0.0)


class CacheWriter:
    """A cache written episode by episode: each array appended to its raw file, so memory holds
    one recording at a time. `finish` writes the index; until then the directory is no cache."""

    def __init__(self, cfg: XR1Config | None, out: Path | str) -> None:
        self.cfg, self.out = cfg, Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "index.json").unlink(missing_ok=True)
        self.files: dict[str, object] = {}
        self.shapes: dict[str, tuple[int, ...]] = {}
        self.dtypes: dict[str, str] = {}
        self.rows = 0
        self.masks: list[np.ndarray] = []
        self.instructions: list[str] = []
        self.sources: list[str] = []
        self.rates: set[float] = set()

    @property
    def count(self) -> int:
        return len(self.instructions)

    def _append(self, name: str, arr: np.ndarray, dtype) -> None:
        arr = np.ascontiguousarray(arr, dtype=dtype)
        if name not in self.files:
            self.files[name] = open(self.out / f"{name}.raw", "wb")  # noqa: SIM115 - until finish
            self.shapes[name], self.dtypes[name] = arr.shape[1:], arr.dtype.str
        elif arr.shape[1:] != self.shapes[name]:
            raise DatasetError(f"{name} has different sizes across recordings: "
                               f"{self.shapes[name]} and {arr.shape[1:]}")
        self.files[name].write(arr.tobytes())

    def add(self, e: Episode) -> None:
        """One recording, checked against the model config and resized to its input size."""
        images = episode_views(e, self.cfg)
        committed = (np.full(e.actions.shape, np.nan, np.float32) if e.committed is None
                     else e.committed)
        self.add_arrays(images, e.states, e.actions, committed, e.action_mask, e.instruction,
                        str(e.path), round(1.0 / e.step_dt, 6) if e.step_dt > 0 else 0.0)

    def add_arrays(self, images: dict[str, np.ndarray], states, actions, committed, action_mask,
                   instruction: str, source: str, rate_hz: float = 0.0) -> None:
        n = len(states)
        for cam, im in images.items():
            self._append(f"images_{cam}", im, np.uint8)
        self._append("states", states, np.float32)
        self._append("actions", actions, np.float32)
        self._append("committed", committed, np.float32)
        self._append("episode", np.full(n, self.count, np.int32), np.int32)
        self.masks.append(np.asarray(action_mask, bool))
        self.instructions.append(instruction)
        self.sources.append(source)
        if rate_hz > 0:
            self.rates.add(rate_hz)
        self.rows += n

    def finish(self, meta: dict | None = None, action_rate_hz: float | None = None) -> Path:
        for f in self.files.values():
            f.close()
        cameras = [k[len("images_"):] for k in self.shapes if k.startswith("images_")]
        rate = action_rate_hz if action_rate_hz is not None else (
            self.rates.pop() if len(self.rates) == 1 else 0.0)
        (self.out / "index.json").write_text(json.dumps({
            "version": CACHE_VERSION, "rows": self.rows, "cameras": cameras,
            "arrays": {k: {"dtype": self.dtypes[k], "shape": [self.rows, *self.shapes[k]]} for k in self.shapes},
            "action_mask": np.logical_and.reduce(self.masks).tolist() if self.masks else [],
            "instructions": self.instructions, "sources": self.sources, "action_rate_hz": rate,
            "meta": meta or {}}, indent=1))
        return self.out


def save_cache(arrays: SampleArrays, out: Path | str, meta: dict | None = None) -> Path:
    """Arrays already in memory, written as one cache (the per-episode split kept)."""
    w = CacheWriter(None, out)
    committed = arrays.committed if arrays.committed is not None else np.full(
        arrays.actions.shape, np.nan, np.float32)
    for ep in range(len(arrays.instructions)):
        rows = np.flatnonzero(arrays.episode == ep)
        w.add_arrays({cam: im[rows] for cam, im in arrays.images.items()}, arrays.states[rows],
                     arrays.actions[rows], committed[rows], arrays.action_mask,
                     arrays.instructions[ep], arrays.sources[ep])
    return w.finish(meta, action_rate_hz=arrays.action_rate_hz)


def load_cache(path: Path | str) -> tuple[SampleArrays, dict]:
    """The cache's arrays, memory-mapped (a batch reads only its own rows)."""
    path = Path(path)
    try:
        index = json.loads((path / "index.json").read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path}: no readable cache index ({e})") from None
    if index.get("version") != CACHE_VERSION:
        raise DatasetError(f"{path}: cache version {index.get('version')}, expected {CACHE_VERSION}")

    def array(name: str) -> np.ndarray:
        spec = index["arrays"][name]
        f = path / f"{name}.raw"
        need = int(np.prod(spec["shape"])) * np.dtype(spec["dtype"]).itemsize
        if not f.is_file() or f.stat().st_size != need:
            raise DatasetError(f"{f}: missing or truncated ({need} bytes expected)")
        return np.memmap(f, dtype=np.dtype(spec["dtype"]), mode="r", shape=tuple(spec["shape"]))

    arrays = SampleArrays(
        images={cam: array(f"images_{cam}") for cam in index["cameras"]},
        # the per-sample vectors in memory (small, and writable as the trainer expects); the
        # views and the committed chunks stay on disk
        states=np.array(array("states")), actions=np.array(array("actions")),
        action_mask=np.asarray(index["action_mask"], bool), episode=np.asarray(array("episode")),
        instructions=list(index["instructions"]), sources=list(index["sources"]),
        committed=array("committed"),
        action_rate_hz=float(index.get("action_rate_hz", 0.0)))  # older caches: unknown
    return arrays, index.get("meta", {})


def norm_stats(states: np.ndarray, actions: np.ndarray) -> NormStats:
    """State q01/q99 (dims that barely move get a unit span centred on them), per-step action
    mean/std of shape (H, D) (NormStats floors a zero std)."""
    q01 = np.quantile(states, 0.01, axis=0)
    q99 = np.quantile(states, 0.99, axis=0)
    flat = (q99 - q01) < MIN_STATE_SPAN
    mid = 0.5 * (q01 + q99)
    q01 = np.where(flat, mid - 0.5, q01)
    q99 = np.where(flat, mid + 0.5, q99)
    return NormStats(q01, q99, actions.mean(axis=0), actions.std(axis=0))


class SampleDataset:
    """A `torch.utils.data.Dataset` over SampleArrays (memory-mapped from a cache: each item
    reads its own rows), for a DataLoader with worker processes: one sample a dict of views
    (h, w, 3) uint8, state (S,), actions (H, D), episode index."""

    def __init__(self, arrays: SampleArrays) -> None:
        self.arrays = arrays

    def __len__(self) -> int:
        return len(self.arrays)

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        a = self.arrays
        return {**{f"image_{cam}": np.asarray(im[i]) for cam, im in a.images.items()},
                "state": a.states[i], "actions": a.actions[i], "episode": int(a.episode[i])}
