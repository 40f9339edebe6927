"""Episodes -> flat training arrays at the policy's input size, a cache on disk, norm stats.

Views are resized once here with the same function the model's image processor applies
(smart_resize to a multiple of 32 within [min_pixels, max_pixels], PIL bicubic), so the
processor's own resize is then the identity and training sees what inference sees.
The cache is plain .npy files (memory-mapped on load) plus a JSON index: no pickle.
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

CACHE_VERSION = 2  # 2: the committed continuations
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


def build_arrays(demos: Demos, cfg: XR1Config) -> SampleArrays:
    """Arrays of episodes already in memory (small sets; see `arrays_from_bags` for many)."""
    builder = _Builder(cfg)
    for e in demos.episodes:
        builder.add(e)
    return builder.finish()


def arrays_from_bags(paths: list, cfg: XR1Config, opt: ReaderOptions | None = None,
                     progress: bool = False) -> tuple[SampleArrays, dict[str, str]]:
    """Read bag by bag, resizing views at once (full-size views of 100+ bags do not fit in
    memory). Returns the arrays and the skipped bags with their reasons."""
    builder = _Builder(cfg)
    skipped: dict[str, str] = {}
    for bag, episode, reason in iter_episodes(paths, opt=opt, progress=progress):
        if episode is None:
            skipped[str(bag)] = reason
        else:
            builder.add(episode)
    if not builder.count:
        raise no_usable(skipped, paths)
    return builder.finish(), skipped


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
        cfg = self.cfg
        s, h, d = e.states.shape[1], e.actions.shape[1], e.actions.shape[2]
        if (s, h, d) != (cfg.state_dim, cfg.chunk_size, cfg.action_dim):
            raise DatasetError(
                f"{e.path}: state dim {s}, horizon {h}, action dim {d}; the model config needs "
                f"state_dim {cfg.state_dim}, chunk_size {cfg.chunk_size}, action_dim {cfg.action_dim}")
        for cam in cfg.cameras:
            size = input_size(cfg, *e.images[cam].shape[1:3])
            self.images[cam].append(resize_views(e.images[cam], size))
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


def save_cache(arrays: SampleArrays, out: Path | str, meta: dict | None = None) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for cam, im in arrays.images.items():
        np.save(out / f"images_{cam}.npy", im)
    for name in ("states", "actions", "action_mask", "episode"):
        np.save(out / f"{name}.npy", getattr(arrays, name))
    committed = arrays.committed
    if committed is None:
        committed = np.full(arrays.actions.shape, np.nan, np.float32)
    np.save(out / "committed.npy", committed)
    (out / "index.json").write_text(json.dumps({
        "version": CACHE_VERSION, "cameras": list(arrays.images), "instructions": arrays.instructions,
        "sources": arrays.sources, "action_rate_hz": arrays.action_rate_hz,
        "meta": meta or {}}, indent=1))
    return out


def load_cache(path: Path | str) -> tuple[SampleArrays, dict]:
    path = Path(path)
    index = json.loads((path / "index.json").read_text())
    if index.get("version") != CACHE_VERSION:
        raise DatasetError(f"{path}: cache version {index.get('version')}, expected {CACHE_VERSION}")
    arrays = SampleArrays(
        images={cam: np.load(path / f"images_{cam}.npy", mmap_mode="r") for cam in index["cameras"]},
        states=np.load(path / "states.npy"), actions=np.load(path / "actions.npy"),
        action_mask=np.load(path / "action_mask.npy"), episode=np.load(path / "episode.npy"),
        instructions=list(index["instructions"]), sources=list(index["sources"]),
        committed=np.load(path / "committed.npy", mmap_mode="r"),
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
