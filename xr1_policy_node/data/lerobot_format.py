"""LeRobotDataset v3.0, written and read with pyarrow and pandas (no lerobot import).

    meta/info.json                     codebase_version "v3.0", fps, robot_type, features, totals,
                                       the data/video path templates
    meta/stats.json                    per feature: mean, std, min, max, count, q01 ... q99
    meta/tasks.parquet                 a pandas frame indexed by the task text, column task_index
    meta/episodes/chunk-000/file-000.parquet   episode_index, tasks, length, data/chunk_index,
                                       data/file_index, dataset_from_index, dataset_to_index, ...
    data/chunk-000/file-000.parquet    one row a frame: observation.state, action,
                                       observation.images.<view>, timestamp, frame_index,
                                       episode_index, index, task_index; one row group an
                                       episode, the next file begun past DATA_FILE_MB

What xr1 writes, one row per camera frame of a recording (its ego frames):
- `observation.state`: the robot's joint positions (the robot description's joint order, its
  names in the feature's `names`), float64 as recorded, so that labels derived from the export
  equal those derived from the bag bit for bit;
- `action`: the joint positions of the next frame (LeRobot's convention for a joint-space
  recording: the target the robot reached next; the last frame repeats its state);
- `observation.base_twist` (vx, vy, wz in the base frame) where the recording has a base;
- `observation.images.{ego,left_wrist,right_wrist}`: dtype `image`, PNG in the parquet
  (lossless, so training from the export sees the bag's pixels).
Writing and reading both hold one episode at a time (DatasetWriter; read_dataset reads an
episode's row groups only), so a dataset need not fit in memory.
Read back, the labels are derived from `observation.state` exactly as from a bag's joint states
(data/labels.py); a dataset of another robot with the same joint names trains the same way.
Reading takes `image` features (PNG/JPEG bytes in the parquet) and `video` features (mp4, one
file a chunk, decoded with PyAV where it is installed).
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
TASKS_PATH = "meta/tasks.parquet"
STATE, ACTION, TWIST = "observation.state", "action", "observation.base_twist"
IMAGE_PREFIX = "observation.images."
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)


class LeRobotFormatError(ValueError):
    """A dataset directory that is not LeRobot v3.0, or one of its files is unreadable."""


@dataclass
class FrameSeries:
    """One episode, a row per frame."""

    task: str
    timestamps: np.ndarray  # (N,) s from the episode's start
    joint_positions: np.ndarray  # (N, n)
    images: dict[str, np.ndarray]  # view -> (N, h, w, 3) uint8
    base_twist: np.ndarray | None = None  # (N, 3)
    name: str = ""  # where it came from (a bag directory), for reports


def is_lerobot_dataset(path: Path) -> bool:
    return (Path(path) / "meta" / "info.json").is_file()


def _png(img: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(img)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def _stats(x: np.ndarray) -> dict[str, list]:
    """LeRobot's per-feature stats over axis 0 (images: per channel, over pixels, in [0, 1])."""
    out = {"mean": x.mean(0), "std": x.std(0), "min": x.min(0), "max": x.max(0)}
    for q, key in zip(QUANTILES, QUANTILE_KEYS, strict=True):
        out[key] = np.quantile(x, q, axis=0)
    return {**{k: np.asarray(v, dtype=float).tolist() for k, v in out.items()}, "count": [int(x.shape[0])]}


def _uint8_stats(counts: np.ndarray) -> dict[str, list]:
    """`_stats` of uint8 pixels scaled to [0, 1], per channel, from their value counts
    (channels, 256): the same figures as over the pixels themselves, in memory that does not
    grow with the dataset."""
    v = np.arange(256) / 255.0
    out: dict[str, list] = {k: [] for k in ("mean", "std", "min", "max", *QUANTILE_KEYS)}
    for h in counts:
        n = int(h.sum())
        mean = float((h * v).sum() / n)
        out["mean"].append(mean)
        out["std"].append(float(np.sqrt((h * (v - mean) ** 2).sum() / n)))
        seen = np.flatnonzero(h)
        out["min"].append(float(v[seen[0]]))
        out["max"].append(float(v[seen[-1]]))
        cum = np.cumsum(h)
        for q, key in zip(QUANTILES, QUANTILE_KEYS, strict=True):  # numpy's linear method
            pos = q * (n - 1)
            lo = int(np.floor(pos))
            # the lo-th and next pixel values in sorted order
            a, b = v[np.searchsorted(cum, [lo, min(lo + 1, n - 1)], side="right")]
            out[key].append(float(a + (b - a) * (pos - lo)))
    return {**out, "count": [int(counts[0].sum())]}


DATA_FILE_MB = 100  # a data file is closed past this size and the next one begun (as LeRobot)
IMAGE_STATS_STRIDE = 8  # image stats over every 8th pixel of each axis of every frame


class DatasetWriter:
    """Writes a LeRobot v3.0 dataset one episode at a time: each episode is a row group of the
    current data file (a new file past DATA_FILE_MB), so memory holds one episode's images, the
    joint columns and, for the image stats, the value counts of a strided sample of the pixels
    (LeRobot also takes them from a sample), never the whole dataset. `close()` writes meta/
    and returns info.json.

        with DatasetWriter(out, joint_names) as w:
            for series in episodes:
                w.add(series)
    """

    def __init__(self, out: Path | str, joint_names: list[str], robot_type: str = "") -> None:
        out = Path(out)
        if out.exists() and any(out.iterdir()):
            raise LeRobotFormatError(f"{out}: exists and is not empty")
        self.out, self.joint_names, self.robot_type = out, list(joint_names), robot_type
        self.views: list[str] = []
        self.has_twist: bool | None = None
        self.tasks: dict[str, int] = {}
        self.ep_rows: list[dict] = []
        self.index = 0
        self.file_index = 0
        self._writer = None
        self._cols: dict[str, list] = {}  # the small columns, all episodes (stats)
        self._pixels: dict[str, np.ndarray] = {}  # view -> (3, 256) counts of sampled pixels
        self._spans: list[tuple[int, float]] = []  # (frames - 1, seconds) an episode: the fps
        self._shape: tuple[int, int] = (0, 0)

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def add(self, e: FrameSeries) -> None:
        import pyarrow as pa

        if not self.views:
            self.views = sorted(e.images)
            self.has_twist = e.base_twist is not None
            self._shape = tuple(int(v) for v in e.images[self.views[0]].shape[1:3])
            self._cols = {k: [] for k in (STATE, ACTION, TWIST, "timestamp", "frame_index",
                                          "episode_index", "index", "task_index")}
            self._pixels = {v: np.zeros((3, 256), np.int64) for v in self.views}
        if sorted(e.images) != self.views or (e.base_twist is not None) != self.has_twist:
            raise LeRobotFormatError(f"{e.name}: views {sorted(e.images)}, base twist "
                                     f"{e.base_twist is not None}; the first episode had "
                                     f"{self.views}, {self.has_twist}")
        n, ei = len(e.timestamps), len(self.ep_rows)
        ti = self.tasks.setdefault(e.task, len(self.tasks))
        q = np.asarray(e.joint_positions, np.float64)
        cols = {STATE: q, ACTION: np.concatenate([q[1:], q[-1:]]),
                "timestamp": np.asarray(e.timestamps - e.timestamps[0], np.float32),
                "frame_index": np.arange(n), "episode_index": np.full(n, ei),
                "index": np.arange(self.index, self.index + n), "task_index": np.full(n, ti)}
        if self.has_twist:
            cols[TWIST] = np.asarray(e.base_twist, np.float64)
        for k, v in cols.items():
            self._cols[k].append(v)
        if n > 1:
            self._spans.append((n - 1, float(e.timestamps[-1] - e.timestamps[0])))
        # float64, as recorded: labels derived from the export equal those from the bag, bit for bit
        vec = lambda x, w: pa.FixedSizeListArray.from_arrays(pa.array(x.ravel(), pa.float64()), w)  # noqa: E731
        image = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
        arrays = {STATE: vec(cols[STATE], q.shape[1]), ACTION: vec(cols[ACTION], q.shape[1]),
                  **({TWIST: vec(cols[TWIST], 3)} if self.has_twist else {}),
                  **{IMAGE_PREFIX + v: pa.array([{"bytes": _png(img), "path": None}
                                                 for img in e.images[v]], type=image)
                     for v in self.views},
                  "timestamp": pa.array(cols["timestamp"], pa.float32()),
                  **{k: pa.array(cols[k], pa.int64())
                     for k in ("frame_index", "episode_index", "index", "task_index")}}
        for v in self.views:
            st = IMAGE_STATS_STRIDE
            sample = e.images[v][:, ::st, ::st].reshape(-1, 3)
            for c in range(3):
                self._pixels[v][c] += np.bincount(sample[:, c], minlength=256)
        table = pa.table(arrays)
        self._write(table)
        self.ep_rows.append({"episode_index": ei, "tasks": [e.task], "length": n,
                             "data/chunk_index": 0, "data/file_index": self.file_index,
                             "dataset_from_index": self.index, "dataset_to_index": self.index + n,
                             "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        self.index += n

    def _write(self, table) -> None:
        import pyarrow.parquet as pq

        path = self.out / DATA_PATH.format(chunk_index=0, file_index=self.file_index)
        if self._writer is not None and path.stat().st_size > DATA_FILE_MB * 2**20:
            self._writer.close()
            self._writer, self.file_index = None, self.file_index + 1
            path = self.out / DATA_PATH.format(chunk_index=0, file_index=self.file_index)
        if self._writer is None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(path, table.schema)
        self._writer.write_table(table)  # one row group: an episode is read back on its own

    def close(self, fps: float | None = None) -> dict:
        """Finish the data file and write meta/; `fps` defaults to the frames over the time of
        every episode (stamps on a 100 Hz sim clock jitter frame to frame)."""
        import pandas as pd
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.__exit__()
        if not self.ep_rows:
            raise LeRobotFormatError(f"{self.out}: no episodes to write")
        if fps is None:
            if sum(t for _, t in self._spans) <= 0:
                raise LeRobotFormatError("too few frames to tell the frame rate")
            fps = sum(n for n, _ in self._spans) / sum(t for _, t in self._spans)
        out = self.out
        (out / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.ep_rows), out / EPISODES_PATH)
        pd.DataFrame({"task_index": list(self.tasks.values())},
                     index=list(self.tasks)).to_parquet(out / TASKS_PATH)
        names, (h, w) = self.joint_names, self._shape
        scalar = lambda dt: {"dtype": dt, "shape": [1], "names": None}  # noqa: E731
        features = {STATE: {"dtype": "float64", "shape": [len(names)], "names": list(names)},
                    ACTION: {"dtype": "float64", "shape": [len(names)], "names": list(names)},
                    **({TWIST: {"dtype": "float64", "shape": [3], "names": ["vx", "vy", "wz"]}}
                       if self.has_twist else {}),
                    **{IMAGE_PREFIX + v: {"dtype": "image", "shape": [h, w, 3],
                                          "names": ["height", "width", "channels"]} for v in self.views},
                    "timestamp": scalar("float32"), "frame_index": scalar("int64"),
                    "episode_index": scalar("int64"), "index": scalar("int64"), "task_index": scalar("int64")}
        n_eps = len(self.ep_rows)
        info = {"codebase_version": CODEBASE_VERSION, "robot_type": self.robot_type or None,
                "total_episodes": n_eps, "total_frames": self.index, "total_tasks": len(self.tasks),
                "chunks_size": 1000, "data_files_size_in_mb": DATA_FILE_MB, "video_files_size_in_mb": 200,
                "fps": int(round(fps)), "splits": {"train": f"0:{n_eps}"},
                "data_path": DATA_PATH, "video_path": None, "features": features}
        col = lambda k: np.concatenate(self._cols[k]).astype(np.float64)  # noqa: E731
        stats = {k: _stats(col(k)) for k in (STATE, ACTION, *((TWIST,) if self.has_twist else ()))}
        for v in self.views:  # per channel, in [0, 1], shaped (3, 1, 1)
            s = _uint8_stats(self._pixels[v])
            stats[IMAGE_PREFIX + v] = {k: (val if k == "count" else [[[c]] for c in val])
                                       for k, val in s.items()}
        for k in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
            stats[k] = _stats(col(k)[:, None])
        (out / "meta/info.json").write_text(json.dumps(info, indent=4))
        (out / "meta/stats.json").write_text(json.dumps(stats, indent=4))
        return info


def _decode_image(cell, where: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    data = cell.get("bytes") if isinstance(cell, dict) else None
    if not data:
        raise LeRobotFormatError(f"{where}: an image with no bytes (images kept as files are not read)")
    try:
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    except (UnidentifiedImageError, OSError) as e:
        raise LeRobotFormatError(f"{where}: undecodable image ({e})") from None


def read_info(root: Path) -> dict:
    try:
        info = json.loads((root / "meta/info.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise LeRobotFormatError(f"{root / 'meta/info.json'}: unreadable ({e})") from None
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise LeRobotFormatError(f"{root}: codebase_version {info.get('codebase_version')!r}, this reads "
                                 f"{CODEBASE_VERSION} (convert older ones with lerobot's converter)")
    for key in (STATE, "timestamp", "episode_index"):
        if key not in info.get("features", {}):
            raise LeRobotFormatError(f"{root}: feature {key} missing from meta/info.json")
    return info


def read_dataset(root: Path | str, views: tuple[str, ...]) -> Iterator[tuple[str, FrameSeries | None, str]]:
    """(episode name, FrameSeries or None, skip reason) for every episode of a v3.0 dataset.

    A data file that cannot be read skips the episodes in it, each with the reason; a broken
    dataset as a whole (no info.json, another version) raises LeRobotFormatError."""
    import pyarrow.parquet as pq

    root = Path(root)
    info = read_info(root)
    feats = info["features"]
    names = feats[STATE].get("names") or []
    image_keys = {v: IMAGE_PREFIX + v for v in views}
    lacking = [k for k in image_keys.values() if k not in feats]
    if lacking:
        raise LeRobotFormatError(f"{root}: no {lacking} (the policy needs the views {list(views)})")
    try:
        import pandas as pd

        tasks = pd.read_parquet(root / TASKS_PATH)
        task_of = {int(i): str(t) for t, i in zip(tasks.index, tasks["task_index"], strict=True)}
        episodes = [pq.read_table(f).to_pylist() for f in sorted((root / "meta/episodes").rglob("*.parquet"))]
    except Exception as e:  # noqa: BLE001 - pyarrow and pandas raise their own kinds
        raise LeRobotFormatError(f"{root}: unreadable metadata ({type(e).__name__}: {e})") from None
    for ep in (row for rows in episodes for row in rows):
        name = f"{root.name}/episode_{int(ep['episode_index']):06d}"
        f = root / info["data_path"].format(chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"])
        try:  # this episode's rows only (its row groups, by their statistics): one in memory
            t = pq.read_table(f, filters=[("episode_index", "=", int(ep["episode_index"]))])
        except Exception as e:  # noqa: BLE001
            yield name, None, f"unreadable: {f.name}: {type(e).__name__}: {' '.join(str(e).split())}"
            continue
        try:
            yield name, _episode(t, ep, root, info, feats, names, image_keys, task_of, name), ""
        except LeRobotFormatError as e:
            yield name, None, str(e)


def _episode(table, ep, root, info, feats, names, image_keys, task_of, name) -> FrameSeries:
    import pyarrow.compute as pc

    rows = table.filter(pc.equal(table["episode_index"], int(ep["episode_index"])))
    if rows.num_rows == 0:
        raise LeRobotFormatError(f"unreadable: {name}: no rows in its data file")
    cols = rows.to_pydict()
    order = np.argsort(np.asarray(cols["frame_index"]))
    q = np.asarray(cols[STATE], dtype=np.float64)[order]
    ts = np.asarray(cols["timestamp"], dtype=np.float64)[order]
    images = {}
    for view, key in image_keys.items():
        if feats[key]["dtype"] == "video":
            images[view] = _video_frames(root, info, key, ep, ts, name)
        else:
            images[view] = np.stack([_decode_image(cols[key][i], f"{name} {key} frame {i}") for i in order])
    twist = np.asarray(cols[TWIST], dtype=np.float64)[order] if TWIST in cols else None
    task = task_of.get(int(cols["task_index"][order[0]]), ep.get("tasks", [""])[0] if ep.get("tasks") else "")
    series = FrameSeries(task, ts, q, images, twist, name)
    series.joint_names = list(names)  # type: ignore[attr-defined]
    return series


def _video_frames(root, info, key, ep, ts, name) -> np.ndarray:
    """The frames of one episode from its chunk's mp4 (from_timestamp onwards), with PyAV."""
    try:
        import av
    except ImportError:
        raise LeRobotFormatError(f"unreadable video: {name} {key}: video features need PyAV "
                                 "(pip install av)") from None
    f = root / info["video_path"].format(video_key=key, chunk_index=ep[f"videos/{key}/chunk_index"],
                                         file_index=ep[f"videos/{key}/file_index"])
    start = float(ep.get(f"videos/{key}/from_timestamp", 0.0))
    want = start + ts
    got, times = [], []
    try:
        with av.open(str(f)) as c:
            for frame in c.decode(video=0):
                t = float(frame.time)
                if t > want[-1] + 0.5 / info["fps"]:
                    break
                if t >= want[0] - 0.5 / info["fps"]:
                    got.append(frame.to_ndarray(format="rgb24"))
                    times.append(t)
    except (av.error.FFmpegError, OSError) as e:
        raise LeRobotFormatError(f"unreadable video: {f.name}: {e}") from None
    if not got:
        raise LeRobotFormatError(f"unreadable video: {f.name}: no frames at {want[0]:.3f} s")
    times_a = np.asarray(times)
    idx = np.abs(times_a[None, :] - want[:, None]).argmin(axis=1)
    return np.stack([got[i] for i in idx])


def series_of(e) -> FrameSeries:
    """The FrameSeries of one read recording (data/episode.Episode: the samples at the frame
    times, their joint positions and images), for DatasetWriter.add."""
    return FrameSeries(e.instruction, np.asarray(e.stamps, float), np.asarray(e.reference_q, float),
                       {v: np.asarray(x) for v, x in e.images.items()}, e.base_twist, str(e.path))

