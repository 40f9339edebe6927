"""Any ROS 2 bag (MCAP or sqlite3) + a topic map -> an Episode, labels derived from the motion.

Read with `rosbags` (its own CDR decoder and ROS 2 Jazzy type store; no rclpy needed). Nothing
of the recording has to come from xr1: no /xr1/action_chunk, no sim topics. The labels are the
recorded future (data/labels.py); the views are the frames nearest each sample time within
the map's tolerance. A recording that cannot be used raises BadRecording with its reason
(missing topics, joints the robot has and the recording lacks, a time gap, stamps that go
back, NaN, unreadable files, a failed episode), so the caller counts it and goes on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xr1_msgs_py import topics
from xr1_policy_node.kinematics.codec import ActionCodec
from xr1_policy_node.kinematics.description import RobotDescription

from .episode import BadRecording, Episode, check_gaps
from .labels import NO_RULES, LabelRules, chunk_from_motion, interpolate
from .topic_map import TopicMap


def _stamp(msg, log_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None and (header.stamp.sec or header.stamp.nanosec):
        return header.stamp.sec + header.stamp.nanosec * 1e-9
    return log_ns * 1e-9


def _increasing(name: str, stamps: np.ndarray) -> None:
    back = np.nonzero(np.diff(stamps) <= 0)[0]
    if back.size:
        i = int(back[0])
        raise BadRecording(f"non-monotonic stamps: {name} goes from t={stamps[i]:.3f} to "
                           f"t={stamps[i + 1]:.3f} s")


def _twist(msg) -> tuple[float, float, float]:
    """(vx, vy, wz) of an Odometry (its twist is in the child, base, frame: REP-105), a Twist
    or a TwistStamped."""
    tw = msg.twist.twist if hasattr(msg, "pose") else getattr(msg, "twist", msg)
    return float(tw.linear.x), float(tw.linear.y), float(tw.angular.z)


def read_mapped_episode(path: Path | str, desc: RobotDescription, codec: ActionCodec,
                        tmap: TopicMap, horizon: int = 30) -> Episode:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if path.name in tmap.failed:
        raise BadRecording("failed episode: listed under failed in the topic map")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except (AnyReaderError, OSError, ValueError, KeyError) as e:
        raise BadRecording(f"unreadable: {' '.join(str(e).split())}") from None
    try:
        by_topic = {c.topic: c for c in reader.connections}
        missing = [t for t in tmap.topics() if t not in by_topic or not by_topic[t].msgcount]
        if missing:
            raise BadRecording(f"missing topics: {missing}")
        raw: dict[str, list] = {t: [] for t in tmap.topics()}
        conns = [by_topic[t] for t in tmap.topics()]
        try:
            for conn, log_ns, data in reader.messages(connections=conns):
                raw[conn.topic].append((log_ns, data, conn.msgtype))
        except Exception as e:  # noqa: BLE001 - rosbags raises its own per storage plugin
            raise BadRecording(f"unreadable: {type(e).__name__}: {' '.join(str(e).split())}") from None

        def decode(topic: str):
            out = []
            for log_ns, data, msgtype in raw[topic]:
                try:
                    msg = reader.deserialize(data, msgtype)
                except Exception as e:  # noqa: BLE001 - a corrupt message in the bag
                    raise BadRecording(f"unreadable: {topic}: {type(e).__name__}: {e}") from None
                out.append((_stamp(msg, log_ns), msg))
            return out

        q_stamps, q = _joint_states(decode(tmap.joint_states), desc, tmap)
        check_gaps(tmap.joint_states, q_stamps, tmap.max_gap_s)
        frames = {}
        for view, topic in tmap.cameras.items():
            got = decode(topic)
            stamps = np.array([s for s, _ in got])
            _increasing(topic, stamps)
            check_gaps(topic, stamps, tmap.max_gap_s)
            frames[view] = (stamps, [m for _, m in got])
        tw_stamps = tw = None
        if tmap.base_twist:
            got = decode(tmap.base_twist)
            tw_stamps = np.array([s for s, _ in got])
            tw = np.array([_twist(m) for _, m in got], dtype=float)
            _increasing(tmap.base_twist, tw_stamps)
            if not np.all(np.isfinite(tw)):
                raise BadRecording(f"NaN: {tmap.base_twist}")
        instruction = _task(tmap, path, decode, q_stamps[0])
    finally:
        reader.close()

    ego = frames["ego"][0]
    if tmap.sample_rate_hz > 0:
        times = np.arange(max(ego[0], q_stamps[0]), min(ego[-1], q_stamps[-1]), 1.0 / tmap.sample_rate_hz)
    else:
        times = ego[(ego >= q_stamps[0]) & (ego <= q_stamps[-1])]
    return episode_from_motion(path, instruction, times, frames, q_stamps, q, tw_stamps, tw, codec,
                               horizon, tmap.action_dt, tmap.camera_tolerance_s,
                               {v: tmap.cameras[v] for v in frames}, tmap.labels)


def episode_from_motion(path: Path, instruction: str, times: np.ndarray, frames: dict, q_stamps: np.ndarray,
                        q: np.ndarray, tw_stamps: np.ndarray | None, tw: np.ndarray | None,
                        codec: ActionCodec, horizon: int, action_dt: float, tolerance_s: float,
                        names: dict[str, str], rules: LabelRules = NO_RULES) -> Episode:
    """Samples at `times`: the frame of each view nearest in time (within tolerance_s; frames:
    view -> (stamps, images or Image messages)), the state and a chunk derived from the joint
    trajectory (q_stamps, q) and the base twist. `names`: what to call a view in errors."""
    from xr1_msgs_py import MessageError, image_to_numpy

    views: dict[str, list[np.ndarray]] = {v: [] for v in frames}
    states, actions, stamps, refs = [], [], [], []
    unmatched = 0
    for t in times:
        picks = {}
        for view, (fs, items) in frames.items():
            i = int(np.argmin(np.abs(fs - t)))
            if abs(fs[i] - t) <= tolerance_s:
                picks[view] = items[i]
        if len(picks) != len(frames):
            unmatched += 1
            continue
        for view, item in picks.items():
            if isinstance(item, np.ndarray):
                views[view].append(item)
                continue
            try:
                views[view].append(np.array(image_to_numpy(item, "rgb8")))
            except MessageError as e:
                raise BadRecording(f"bad image: {names[view]}: {e}") from None
        a, ref = chunk_from_motion(codec, q_stamps, q, float(t), horizon, action_dt, tw_stamps, tw,
                                   rules)
        states.append(codec.state_vector(ref))
        actions.append(a)
        stamps.append(float(t))
        refs.append(ref)
    if len(states) < 2:
        raise BadRecording(f"gap: only {len(states)} sample times have all three views within "
                           f"{tolerance_s} s")
    try:
        images = {v: np.stack(x) for v, x in views.items()}
    except ValueError as e:
        raise BadRecording(f"bad image: frames of different sizes ({e})") from None
    mask = np.ones(codec.layout.dim, dtype=bool)
    for e in codec.layout.entries:
        if e.masked:
            mask[e.slice] = False
    base = None
    if tw is not None and tw_stamps is not None and len(tw_stamps):
        base = interpolate(tw_stamps, tw, np.maximum(np.asarray(stamps), tw_stamps[0])).astype(np.float32)
    return Episode(path, instruction, images, np.asarray(states, np.float32), np.stack(actions), mask,
                   np.asarray(stamps), np.asarray(refs), None, unmatched, action_dt, base)


def _joint_states(msgs: list, desc: RobotDescription, tmap: TopicMap) -> tuple[np.ndarray, np.ndarray]:
    """(M,) stamps and (M, n) positions in the robot's joint order."""
    need = desc.joint_order
    stamps, rows = [], []
    for stamp, msg in msgs:
        names = [tmap.joint_names.get(n, n) for n in msg.name]
        index = {n: i for i, n in enumerate(names)}
        lacking = [j for j in need if j not in index]
        if lacking:
            raise BadRecording(f"unknown joints: {tmap.joint_states} lacks the robot's {lacking} "
                               f"(map recorded names to them under joint_names)")
        pos = np.asarray(msg.position, dtype=float)
        if pos.size != len(names):
            raise BadRecording(f"bad joint state: {len(names)} names, {pos.size} positions at t={stamp:.3f}")
        row = pos[[index[j] for j in need]]
        if not np.all(np.isfinite(row)):
            raise BadRecording(f"NaN: {tmap.joint_states} at t={stamp:.3f} s")
        stamps.append(stamp)
        rows.append(row)
    stamps_a = np.asarray(stamps)
    _increasing(tmap.joint_states, stamps_a)
    return stamps_a, np.asarray(rows)


def _task(tmap: TopicMap, path: Path, decode, first: float) -> str:
    kind, value = next(iter(tmap.task.items()))
    if kind == "text":
        return value
    if kind == "file":
        f = path / value
        try:
            text = f.read_text().strip()
        except OSError as e:
            raise BadRecording(f"missing task: {f}: {e.strerror}") from None
        if not text:
            raise BadRecording(f"missing task: {f} is empty")
        return text
    texts = decode(value)
    before = [m.data for s, m in texts if s <= first + 1e-3] or [texts[0][1].data]
    return str(before[-1])


def read_lerobot_episodes(root: Path | str, desc: RobotDescription, codec: ActionCodec, horizon: int = 30,
                          action_dt: float = 1 / 30, rules: LabelRules = NO_RULES):
    """(name, Episode or None, skip reason) for every episode of a LeRobotDataset v3.0 directory
    (data/lerobot_format.py): labels derived from `observation.state` (the joint positions,
    matched to the robot by the feature's joint names) as from a bag's joint states, with
    `rules` (a topic map's labels:)."""
    from .lerobot_format import LeRobotFormatError, read_dataset, read_info

    root = Path(root)
    try:
        info = read_info(root)
    except LeRobotFormatError as e:
        raise BadRecording(str(e)) from None
    fps = float(info["fps"])
    names = list(info["features"]["observation.state"].get("names") or [])
    lacking = [j for j in desc.joint_order if j not in names]
    views = tuple(c.key for c in topics.CAMERA_TABLE)
    try:
        series_iter = read_dataset(root, views)
        for name, series, why in series_iter:
            if series is None:
                yield name, None, why
                continue
            if lacking:
                yield name, None, (f"unknown joints: observation.state names lack the robot's {lacking}")
                continue
            q = series.joint_positions[:, [names.index(j) for j in desc.joint_order]]
            if not np.all(np.isfinite(q)):
                yield name, None, "NaN: observation.state"
                continue
            ts = series.timestamps
            try:
                _increasing("timestamp", ts)
                frames = {v: (ts, list(series.images[v])) for v in views}
                e = episode_from_motion(Path(root) / name.split("/", 1)[1], series.task, ts, frames, ts, q,
                                        ts if series.base_twist is not None else None, series.base_twist,
                                        codec, horizon, action_dt, 0.5 / fps,
                                        {v: f"observation.images.{v}" for v in views}, rules)
            except BadRecording as e:
                yield name, None, str(e)
                continue
            yield name, e, ""
    except LeRobotFormatError as e:
        raise BadRecording(str(e)) from None
