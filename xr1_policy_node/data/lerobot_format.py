"""LeRobotDataset v3.0, written and read with pyarrow and pandas (no lerobot import).

    meta/info.json                     codebase_version "v3.0", fps, robot_type, features, totals,
                                       the data/video path templates
    meta/stats.json                    per feature: mean, std, min, max, count, q01 ... q99
    meta/tasks.parquet                 a pandas frame indexed by the task text, column task_index
    meta/episodes/chunk-000/file-000.parquet   episode_index, tasks, length, data/chunk_index,
                                       data/file_index, dataset_from_index, dataset_to_index, ...
    data/chunk-000/file-000.parquet    one row a frame: observation.state, action,
                                       observation.images.<view>, timestamp, frame_index,
                                       episode_index, index, task_index

What xr1 writes, one row per camera frame of a recording (its ego frames):
- `observation.state`: the robot's joint positions (the robot description's joint order, its
  names in the feature's `names`), float64 as recorded, so that labels derived from the export
  equal those derived from the bag bit for bit;
- `action`: the joint positions of the next frame (LeRobot's convention for a joint-space
  recording: the target the robot reached next; the last frame repeats its state);
- `observation.base_twist` (vx, vy, wz in the base frame) where the recording has a base;
- `observation.images.{ego,left_wrist,right_wrist}`: dtype `image`, PNG in the parquet
  (lossless, so training from the export sees the bag's pixels).
Read back, the labels are derived from `observation.state` exactly as from a bag's joint states
(data/labels.py); a dataset of another robot with the same joint names trains the same way.
Reading takes `image` features (PNG/JPEG bytes in the parquet) and `video` features (mp4, one
file a chunk, decoded with PyAV where it is installed).
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterable, Iterator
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
    for q in QUANTILES:
        out[f"q{round(q * 100):02d}"] = np.quantile(x, q, axis=0)
    return {**{k: np.asarray(v, dtype=float).tolist() for k, v in out.items()}, "count": [int(x.shape[0])]}


def write_dataset(out: Path | str, episodes: Iterable[FrameSeries], fps: float, joint_names: list[str],
                  robot_type: str = "") -> dict:
    """Write the episodes as one LeRobot v3.0 dataset (a single data file); returns info.json."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise LeRobotFormatError(f"{out}: exists and is not empty")
    episodes = list(episodes)
    if not episodes:
        raise LeRobotFormatError(f"{out}: no episodes to write")
    views = sorted(episodes[0].images)
    has_twist = all(e.base_twist is not None for e in episodes)
    tasks: dict[str, int] = {}
    cols: dict[str, list] = {k: [] for k in (STATE, ACTION, "timestamp", "frame_index", "episode_index",
                                             "index", "task_index", *(IMAGE_PREFIX + v for v in views))}
    if has_twist:
        cols[TWIST] = []
    ep_rows, index = [], 0
    for ei, e in enumerate(episodes):
        n = len(e.timestamps)
        ti = tasks.setdefault(e.task, len(tasks))
        q = np.asarray(e.joint_positions, np.float64)
        cols[STATE] += list(q)
        cols[ACTION] += list(np.concatenate([q[1:], q[-1:]]))
        cols["timestamp"] += list(np.asarray(e.timestamps - e.timestamps[0], np.float32))
        cols["frame_index"] += list(range(n))
        cols["episode_index"] += [ei] * n
        cols["index"] += list(range(index, index + n))
        cols["task_index"] += [ti] * n
        for v in views:
            cols[IMAGE_PREFIX + v] += [{"bytes": _png(img), "path": None} for img in e.images[v]]
        if has_twist:
            cols[TWIST] += list(np.asarray(e.base_twist, np.float64))
        ep_rows.append({"episode_index": ei, "tasks": [e.task], "length": n, "data/chunk_index": 0,
                        "data/file_index": 0, "dataset_from_index": index, "dataset_to_index": index + n,
                        "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0})
        index += n
    # float64, as recorded: labels derived from the export equal those from the bag, bit for bit
    vec = lambda k, w: pa.array([np.asarray(r, np.float64) for r in cols[k]], type=pa.list_(pa.float64(), w))  # noqa: E731
    image = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    arrays = {STATE: vec(STATE, len(joint_names)), ACTION: vec(ACTION, len(joint_names)),
              **({TWIST: vec(TWIST, 3)} if has_twist else {}),
              **{IMAGE_PREFIX + v: pa.array(cols[IMAGE_PREFIX + v], type=image) for v in views},
              "timestamp": pa.array(cols["timestamp"], pa.float32()),
              **{k: pa.array(cols[k], pa.int64()) for k in ("frame_index", "episode_index", "index", "task_index")}}
    (out / "data/chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(arrays), out / DATA_PATH.format(chunk_index=0, file_index=0))
    (out / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(ep_rows), out / EPISODES_PATH)
    pd.DataFrame({"task_index": list(tasks.values())}, index=list(tasks)).to_parquet(out / TASKS_PATH)

    h, w = episodes[0].images[views[0]].shape[1:3]
    scalar = lambda dt: {"dtype": dt, "shape": [1], "names": None}  # noqa: E731
    features = {STATE: {"dtype": "float64", "shape": [len(joint_names)], "names": list(joint_names)},
                ACTION: {"dtype": "float64", "shape": [len(joint_names)], "names": list(joint_names)},
                **({TWIST: {"dtype": "float64", "shape": [3], "names": ["vx", "vy", "wz"]}} if has_twist else {}),
                **{IMAGE_PREFIX + v: {"dtype": "image", "shape": [int(h), int(w), 3],
                                      "names": ["height", "width", "channels"]} for v in views},
                "timestamp": scalar("float32"), "frame_index": scalar("int64"),
                "episode_index": scalar("int64"), "index": scalar("int64"), "task_index": scalar("int64")}
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type or None,
            "total_episodes": len(episodes), "total_frames": index, "total_tasks": len(tasks),
            "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200,
            "fps": int(round(fps)), "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH, "video_path": None, "features": features}
    stats = {k: _stats(np.stack(cols[k]).astype(np.float64)) for k in (STATE, ACTION)}
    if has_twist:
        stats[TWIST] = _stats(np.stack(cols[TWIST]).astype(np.float64))
    for v in views:  # per channel over every pixel of every frame, in [0, 1], shaped (3, 1, 1)
        px = np.concatenate([e.images[v].reshape(-1, 3) for e in episodes]).astype(np.float64) / 255.0
        s = _stats(px)
        stats[IMAGE_PREFIX + v] = {k: (val if k == "count" else [[[c]] for c in val]) for k, val in s.items()}
    for k in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        stats[k] = _stats(np.asarray(cols[k], np.float64)[:, None])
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
    tables: dict[Path, object] = {}
    for ep in (row for rows in episodes for row in rows):
        name = f"{root.name}/episode_{int(ep['episode_index']):06d}"
        f = root / info["data_path"].format(chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"])
        try:
            if f not in tables:
                tables[f] = pq.read_table(f)
            t = tables[f]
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


def series_from_episodes(episodes: list, robot_yaml: Path | str) -> tuple[list[FrameSeries], float, list[str]]:
    """(series, fps, joint names) of read recordings (data/episode.Episode: the samples at the
    frame times, their joint positions and images) for write_dataset."""
    from xr1_policy_node.kinematics.description import RobotDescription

    names = list(RobotDescription.load(robot_yaml).joint_order)
    # frames over time, whole episodes: stamps on a 100 Hz sim clock jitter frame to frame
    spans = [(len(e.stamps) - 1, e.stamps[-1] - e.stamps[0]) for e in episodes if len(e.stamps) > 1]
    if not spans or sum(t for _, t in spans) <= 0:
        raise LeRobotFormatError("too few frames to tell the frame rate")
    fps = sum(n for n, _ in spans) / sum(t for _, t in spans)
    series = [FrameSeries(e.instruction, np.asarray(e.stamps, float), np.asarray(e.reference_q, float),
                          {v: np.asarray(x) for v, x in e.images.items()}, e.base_twist, str(e.path))
              for e in episodes]
    return series, fps, names
