"""Demonstration bags -> training samples (three views, instruction, state, H actions, mask).

A sample is one ActionChunk of the recording: its actions are the H targets in the action
layout, relative to its reference state (exactly the expert's command); the views are the
camera frames nearest to the chunk's stamp (within `match_tol_s`), the state is the
kinematics' `state_vector` of the reference joint positions, the instruction the last one
published before the chunk.

A recording that cannot be used is skipped with its reason (missing topics, a gap in a stream,
a mismatched action layout, NaN, a failed episode, unreadable file); `read_demos` raises
`DatasetError` when nothing usable is left. A truncated bag (crash) is used up to where it
can be read.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from xr1_policy_node.kinematics.codec import ActionCodec
from xr1_policy_node.kinematics.description import RobotDescription
from xr1_policy_node.recording.demo_format import (
    CAMERA_TOPICS,
    CHUNK_TOPIC,
    EXEC_EVERY,
    INSTRUCTION_TOPIC,
    MILESTONES_TOPIC,
)

from .committed import executing_continuations
from .episode import BadRecording, Episode, check_gaps
from .lerobot_format import is_lerobot_dataset

DEFAULT_ROBOT = Path(__file__).resolve().parents[2] / "config/robots/xr1_bimanual/robot.yaml"
REQUIRED_TOPICS = (*CAMERA_TOPICS.values(), INSTRUCTION_TOPIC, CHUNK_TOPIC)


class DatasetError(ValueError):
    """No usable demonstration, or a dataset that does not fit the model."""


@dataclass(frozen=True)
class ReaderOptions:
    match_tol_s: float = 0.05  # max |camera stamp - chunk stamp| for a sample's views
    max_gap_s: float = 0.5  # a longer gap between consecutive chunks or frames skips the bag
    require_success: bool = True  # skip episodes whose /sim/milestones says not placed
    frame_stride: int = 1  # use every k-th chunk
    exec_every: int = EXEC_EVERY  # the recorder executed every k-th chunk (DemoOptions)
    min_samples: int = 5  # fewer usable samples than this skips the bag
    # a topic map (data/topic_map.py): read any ROS 2 bag through it, labels derived from the
    # recorded motion (data/mapped_reader.py), no chunk topic needed; "": xr1's demo bags
    topic_map: str = ""
    horizon: int = 30  # H of the derived labels (the model's chunk_size)


@dataclass
class Demos:
    episodes: list[Episode]
    skipped: dict[str, str] = field(default_factory=dict)  # path -> reason
    kept_counts: list[int] = field(default_factory=list)  # samples per episode when keep=False

    def report(self) -> dict[str, object]:
        reasons = Counter(r.split(":")[0] for r in self.skipped.values())
        counts = [len(e) for e in self.episodes] + self.kept_counts
        return {"used": len(counts), "samples": sum(counts),
                "skipped": len(self.skipped), "skip_reasons": dict(reasons),
                "skipped_files": self.skipped}


def _deserialize(data: bytes, type_name: str):
    from rclpy.serialization import deserialize_message

    from xr1_policy_node.recording.record_cli import _msg_class

    return deserialize_message(data, _msg_class(type_name))


def read_episode(path: Path | str, desc: RobotDescription, codec: ActionCodec,
                 opt: ReaderOptions | None = None) -> Episode:
    """One recording -> Episode; raises BadRecording with the reason."""
    from xr1_msgs_py import MessageError, image_to_numpy, msg_to_chunk, stamp_to_sec
    from xr1_msgs_py.bag.reader import inspect, iter_messages

    opt = opt or ReaderOptions()
    path = Path(path)
    try:
        report = inspect(path)
    except (OSError, ValueError) as e:
        raise BadRecording(f"unreadable: {e}") from None
    if report.message_count == 0:
        raise BadRecording(f"unreadable: no readable messages ({report.describe()})")
    raw: dict[str, list[tuple[str, int, bytes]]] = {}
    for topic, type_name, log_ns, data in iter_messages(path):
        raw.setdefault(topic, []).append((type_name, log_ns, data))
    missing = [t for t in REQUIRED_TOPICS if not raw.get(t)]
    if missing:
        raise BadRecording(f"missing topics: {missing}")

    if opt.require_success and raw.get(MILESTONES_TOPIC):
        last = json.loads(_deserialize(raw[MILESTONES_TOPIC][-1][2], raw[MILESTONES_TOPIC][-1][0]).data)
        if not last.get("placed", False):
            raise BadRecording("failed episode: /sim/milestones says the cube was not placed")

    instructions = [(ns, _deserialize(d, t).data) for t, ns, d in raw[INSTRUCTION_TOPIC]]
    layout = desc.action_layout
    dim = layout.entries[-1].stop

    frames: dict[str, tuple[np.ndarray, list]] = {}
    for cam, topic in CAMERA_TOPICS.items():
        stamps, msgs = [], []
        for t, _, d in raw[topic]:
            msg = _deserialize(d, t)
            stamps.append(stamp_to_sec(msg.header.stamp))
            msgs.append(msg)
        stamps_a = np.asarray(stamps)
        check_gaps(topic, stamps_a, opt.max_gap_s)
        frames[cam] = (stamps_a, msgs)

    chunks = []
    for t, _, d in raw[CHUNK_TOPIC]:
        try:
            c = msg_to_chunk(_deserialize(d, t))
        except MessageError as e:
            reason = "NaN" if "non-finite" in str(e) else "bad chunk"
            raise BadRecording(f"{reason}: {CHUNK_TOPIC}: {e}") from None
        if c.layout_version != str(layout.version) or c.action_dim != dim:
            raise BadRecording(
                f"mismatched action layout: chunk has layout {c.layout_version!r} with D="
                f"{c.action_dim}, the robot's is {layout.version!r} with D={dim}")
        chunks.append(c)
    check_gaps(CHUNK_TOPIC, np.array([c.stamp for c in chunks]), opt.max_gap_s)
    horizons = {c.horizon for c in chunks}
    if len(horizons) != 1:
        raise BadRecording(f"mismatched action layout: chunks of different horizons {sorted(horizons)}")

    all_refs = [_reference_q(c.reference, desc.joint_order) for c in chunks]
    for c, q in zip(chunks, all_refs, strict=True):
        if not np.all(np.isfinite(q)):
            raise BadRecording(f"NaN: reference state of chunk {c.chunk_id}")
    ids = np.array([c.chunk_id for c in chunks])
    committed_all = executing_continuations(
        ids - ids.min(), np.array([c.stamp for c in chunks]),
        np.stack([np.asarray(c.actions, dtype=np.float32) for c in chunks]), np.stack(all_refs),
        codec, opt.exec_every, chunks[0].step_dt)

    views: dict[str, list[np.ndarray]] = {cam: [] for cam in CAMERA_TOPICS}
    states, actions, stamps, refs, committed = [], [], [], [], []
    unmatched = 0
    for k in range(0, len(chunks), opt.frame_stride):
        c = chunks[k]
        picks = {}
        for cam, (fs, msgs) in frames.items():
            i = int(np.argmin(np.abs(fs - c.stamp)))
            if abs(fs[i] - c.stamp) <= opt.match_tol_s:
                picks[cam] = msgs[i]
        if len(picks) != len(frames):
            unmatched += 1
            continue
        q = all_refs[k]
        for cam, msg in picks.items():
            try:
                views[cam].append(image_to_numpy(msg, "rgb8"))
            except MessageError as e:
                raise BadRecording(f"bad image: {CAMERA_TOPICS[cam]}: {e}") from None
        states.append(codec.state_vector(q))
        actions.append(np.asarray(c.actions, dtype=np.float32))
        stamps.append(c.stamp)
        refs.append(q)
        committed.append(committed_all[k])
    if len(states) < opt.min_samples:
        raise BadRecording(f"gap: only {len(states)} chunks have camera frames within "
                           f"{opt.match_tol_s} s (min {opt.min_samples})")
    first = min(stamps)
    before = [s for ns, s in instructions if ns <= first * 1e9 + 1e6] or [instructions[0][1]]
    try:
        images = {cam: np.stack(v) for cam, v in views.items()}
    except ValueError as e:
        raise BadRecording(f"bad image: frames of different sizes ({e})") from None
    mask = np.ones(dim, dtype=bool)
    for e in layout.entries:
        if e.masked:
            mask[e.slice] = False
    return Episode(path, before[-1], images, np.asarray(states, np.float32),
                   np.stack(actions), mask, np.asarray(stamps), np.asarray(refs),
                   np.stack(committed), unmatched, float(chunks[0].step_dt))


def _reference_q(ref, joint_order: tuple[str, ...]) -> np.ndarray:
    """The chunk's reference positions in the robot's joint order."""
    missing = [j for j in joint_order if j not in ref.names]
    if missing or ref.position is None:
        raise BadRecording(f"bad reference state: lacks joints {missing or 'positions'}")
    index = {n: i for i, n in enumerate(ref.names)}
    return np.asarray(ref.position, dtype=np.float64)[[index[j] for j in joint_order]]


def _is_bag(d: Path) -> bool:
    return any(d.glob("*.mcap")) or any(d.glob("*.db3")) or is_lerobot_dataset(d)


def find_bags(paths: list[str | Path]) -> list[Path]:
    """Recordings under `paths`: bag directories (an .mcap or sqlite3 .db3 file in them) and
    LeRobotDataset v3.0 directories (meta/info.json)."""
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise DatasetError(f"{p}: no such file or directory")
        if p.is_file() or _is_bag(p):
            found.append(p)
        else:
            found += sorted(d for d in p.iterdir() if d.is_dir() and _is_bag(d))
    return found


def iter_episodes(paths: list[str | Path], robot_yaml: str | Path = DEFAULT_ROBOT,
                  opt: ReaderOptions | None = None, progress: bool = False):
    """(bag, Episode or None, skip reason) for every bag under `paths`, one at a time."""
    from tqdm import tqdm

    desc = RobotDescription.load(robot_yaml)
    codec = ActionCodec(desc)
    bags = find_bags(paths)
    if not bags:
        raise DatasetError(f"no recordings (directories with an .mcap or .db3 file) under {paths}")
    read = lambda bag: read_episode(bag, desc, codec, opt)  # noqa: E731
    from_map: dict = {}  # a topic map's action rate and label rules, for a LeRobot dataset too
    if opt is not None and opt.topic_map:
        from .mapped_reader import read_mapped_episode
        from .topic_map import TopicMap, TopicMapError

        try:
            tmap = TopicMap.load(opt.topic_map)
        except TopicMapError as e:
            raise DatasetError(str(e)) from e
        read = lambda bag: read_mapped_episode(bag, desc, codec, tmap, opt.horizon)  # noqa: E731
        from_map = {"action_dt": tmap.action_dt, "rules": tmap.labels}  # (its topics do not apply)
    for bag in tqdm(bags, desc="reading demos", unit="bag", disable=not progress):
        if is_lerobot_dataset(bag):  # many episodes in one directory
            from .mapped_reader import read_lerobot_episodes

            try:
                for name, episode, why in read_lerobot_episodes(bag, desc, codec, opt.horizon if opt else 30,
                                                                **from_map):
                    yield bag.parent / name, episode, why
            except BadRecording as e:
                yield bag, None, str(e)
            continue
        try:
            yield bag, read(bag), ""
        except BadRecording as e:
            yield bag, None, str(e)


def no_usable(skipped: dict[str, str], paths: list[str | Path]) -> DatasetError:
    reasons = "; ".join(f"{Path(k).name}: {v}" for k, v in list(skipped.items())[:5])
    return DatasetError(f"no usable recording among {len(skipped)} under {paths}: {reasons}")


def read_demos(paths: list[str | Path], robot_yaml: str | Path = DEFAULT_ROBOT,
               opt: ReaderOptions | None = None, progress: bool = False,
               keep: bool = True, each: Callable[[Episode], None] | None = None) -> Demos:
    """Every bag under `paths`; bad ones skipped with their reason. DatasetError if none usable.

    keep=False keeps only the counts (for inspecting many bags without holding their images);
    `each` is handed every usable episode as it is read (to write it out, one at a time).
    """
    demos = Demos([])
    used = 0
    for bag, episode, reason in iter_episodes(paths, robot_yaml, opt, progress):
        if episode is None:
            demos.skipped[str(bag)] = reason
            continue
        used += 1
        if each is not None:
            each(episode)
        if keep:
            demos.episodes.append(episode)
        else:
            demos.kept_counts.append(len(episode))
    if not used:
        raise no_usable(demos.skipped, paths)
    return demos
