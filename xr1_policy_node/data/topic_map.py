"""A topic map: how any ROS 2 recording's topics become the policy's inputs and labels.

    cameras:                     # view key -> image topic (sensor_msgs/Image); all three views
      ego: /camera/ego/image_raw
      left_wrist: /camera/left_wrist/image_raw
      right_wrist: /camera/right_wrist/image_raw
    joint_states: /joint_states  # sensor_msgs/JointState, positions in the robot's units
    joint_names: {}              # recorded name -> the robot description's name, where they differ
    base_twist: ""               # "" (no base), a nav_msgs/Odometry topic (its twist, in the
                                 # base frame by REP-105) or a geometry_msgs/Twist[Stamped] topic
    task:                        # where the instruction comes from: one of
      topic: /instruction        #   a std_msgs/String topic (the last one before the first sample)
      # text: "pick up the cube" #   the same text for every episode
      # file: task.txt           #   a file beside each bag (its path relative to the bag directory)
    failed: []                   # bag directory names to leave out (failed demonstrations)
    action_rate_hz: 30           # the model's action rate: labels are the recorded future at it
    sample_rate_hz: 0            # samples per second of recording (0: one per ego frame)
    max_gap_s: 0.5               # a longer gap in any mapped stream skips the recording
    camera_tolerance_s: 0.05     # max |frame stamp - sample time| for each view
    labels:                      # optional (data/labels.LabelRules; each off unless given;
                                 # also for a LeRobot dataset trained with --topic-map)
      grasp_below: 0.06          #   a gripper opening under this (m) is labelled the close
      grasp_command: 0.02        #   command given (a closed gripper reads the object's width)
      twist_deadband: [0.02, 0.02, 0.1]  # base speeds under this (vx, vy, wz) labelled 0

One bag directory is one episode. Stamps are the messages' header stamps where they have one
(the recorded receive time otherwise). `config/topic_maps/xr1_sim.yaml` is the sim bridge's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from xr1_msgs_py import topics

from .labels import NO_RULES, LabelRules

VIEWS = tuple(c.key for c in topics.CAMERA_TABLE)
TASK_SOURCES = ("topic", "text", "file")


class TopicMapError(ValueError):
    """A topic map that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class TopicMap:
    cameras: dict[str, str]
    joint_states: str = "/joint_states"
    joint_names: dict[str, str] = field(default_factory=dict)
    base_twist: str = ""
    task: dict[str, str] = field(default_factory=lambda: {"topic": "/instruction"})
    failed: tuple[str, ...] = ()
    action_rate_hz: float = 30.0
    sample_rate_hz: float = 0.0
    max_gap_s: float = 0.5
    camera_tolerance_s: float = 0.05
    labels: LabelRules = NO_RULES
    source: str = "topic map"  # the file it came from, for errors

    @classmethod
    def load(cls, path: Path | str) -> TopicMap:
        path = Path(path)
        try:
            raw = yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
            raise TopicMapError(f"{path}: unreadable topic map ({' '.join(str(e).split())})") from e
        return cls.from_dict(raw, str(path))

    @classmethod
    def from_dict(cls, raw: Any, source: str = "topic map") -> TopicMap:
        if not isinstance(raw, dict):
            raise TopicMapError(f"{source}: a topic map is a mapping")
        known = {f.name for f in dataclasses.fields(cls)} - {"source"}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise TopicMapError(f"{source}: unknown keys {unknown} (known: {sorted(known)})")
        if "cameras" not in raw:
            raise TopicMapError(f"{source}: cameras: missing (view -> image topic for {list(VIEWS)})")
        cams = raw["cameras"]
        if not isinstance(cams, dict) or set(cams) != set(VIEWS) or \
                not all(isinstance(t, str) and t for t in cams.values()):
            raise TopicMapError(f"{source}: cameras: needs exactly the views {list(VIEWS)}, each an "
                                f"image topic; got {cams!r}")
        task = raw.get("task", {"topic": "/instruction"})
        if not isinstance(task, dict) or len(task) != 1 or next(iter(task)) not in TASK_SOURCES \
                or not isinstance(next(iter(task.values())), str):
            raise TopicMapError(f"{source}: task: one of {{topic: T}}, {{text: S}}, {{file: F}}; got {task!r}")
        names = raw.get("joint_names") or {}
        if not isinstance(names, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                  for k, v in names.items()):
            raise TopicMapError(f"{source}: joint_names: recorded name -> robot name, got {names!r}")
        failed = raw.get("failed") or []
        if not isinstance(failed, list) or not all(isinstance(f, str) for f in failed):
            raise TopicMapError(f"{source}: failed: a list of bag directory names, got {failed!r}")
        values: dict[str, Any] = {"cameras": {k: str(v) for k, v in cams.items()}, "task": dict(task),
                                  "joint_names": dict(names), "failed": tuple(failed), "source": source}
        for key in ("joint_states", "base_twist"):
            if key in raw:
                if not isinstance(raw[key], str):
                    raise TopicMapError(f"{source}: {key}: a topic name, got {raw[key]!r}")
                values[key] = raw[key]
        for key in ("action_rate_hz", "sample_rate_hz", "max_gap_s", "camera_tolerance_s"):
            if key in raw:
                v = raw[key]
                if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or \
                        (v == 0 and key != "sample_rate_hz"):
                    raise TopicMapError(f"{source}: {key}: a positive number, got {v!r}")
                values[key] = float(v)
        if "labels" in raw:
            values["labels"] = _label_rules(raw["labels"], source)
        if not values.get("joint_states", cls.joint_states):
            raise TopicMapError(f"{source}: joint_states: the JointState topic is required")
        return cls(**values)

    @property
    def action_dt(self) -> float:
        return 1.0 / self.action_rate_hz

    def topics(self) -> list[str]:
        """Every topic this map reads."""
        out = [*self.cameras.values(), self.joint_states]
        if self.base_twist:
            out.append(self.base_twist)
        if "topic" in self.task:
            out.append(self.task["topic"])
        return out


def _label_rules(raw: Any, source: str) -> LabelRules:
    known = {f.name for f in dataclasses.fields(LabelRules)}
    if not isinstance(raw, dict) or set(raw) - known:
        raise TopicMapError(f"{source}: labels: a mapping of {sorted(known)}, got {raw!r}")
    number = lambda v: not isinstance(v, bool) and isinstance(v, (int, float)) and v >= 0  # noqa: E731
    for key in ("grasp_below", "grasp_command"):
        if key in raw and not number(raw[key]):
            raise TopicMapError(f"{source}: labels: {key}: a number >= 0 (m), got {raw[key]!r}")
    if ("grasp_below" in raw) != ("grasp_command" in raw):
        raise TopicMapError(f"{source}: labels: grasp_below and grasp_command go together")
    band = raw.get("twist_deadband", [0.0, 0.0, 0.0])
    if not isinstance(band, list) or len(band) != 3 or not all(number(b) for b in band):
        raise TopicMapError(f"{source}: labels: twist_deadband: [vx, vy, wz], each >= 0, got {band!r}")
    return LabelRules(grasp_below=float(raw.get("grasp_below", 0.0)),
                      grasp_command=float(raw.get("grasp_command", 0.0)),
                      twist_deadband=tuple(float(b) for b in band))
