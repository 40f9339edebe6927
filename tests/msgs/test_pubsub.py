"""Every message type of the stack crosses a process boundary on real rclpy (Fast DDS).

The test process publishes, tests/msgs/ros_peer.py subscribes in another process and prints
what it got; QoS pairs that ROS 2 says match deliver, best-effort writer -> reliable reader
does not (the writer never even matches the reader).
"""

from __future__ import annotations

import json
import queue
import time

import numpy as np
from msgs_helpers import peer_args
from rclpy.qos import QoSProfile, ReliabilityPolicy

from xr1_msgs_py import (
    ActionChunkData,
    JointArrays,
    chunk_to_msg,
    numpy_to_image,
    numpy_to_joint_state,
    qos,
    set_mode,
)
from xr1_msgs_py.msgtools import (
    get_message_class,
    message_to_dict,
    set_message_fields,
    type_name_of,
)


def _from(type_name: str, values: dict):
    return set_message_fields(get_message_class(type_name)(check_fields=True), values)


def _stack_messages() -> dict[str, tuple[object, QoSProfile]]:
    """topic -> (message, QoS profile used by both ends, as the stack uses it)."""
    rng = np.random.default_rng(0)
    names = ["base_x", "torso_lift", "left_gripper"]
    status = _from("xr1_msgs/msg/PolicyStatus", {
        "instruction": "pick", "chunks_received": 3, "faults": ["stale:/joint_states"],
        "inference_latency_p50": 0.25})
    set_mode(status, 2)
    chunk = chunk_to_msg(ActionChunkData(
        actions=rng.normal(size=(30, 19)).astype(np.float32), stamp=12.5, chunk_id=7,
        episode_id=2, step_dt=1 / 30, layout_version="v1", prefix_length=4,
        reference=JointArrays(tuple(names), np.array([0.1, 0.2, 0.03]), stamp=12.5),
        source="test", inference_latency=0.08))
    return {
        "/t/image": (numpy_to_image(rng.integers(0, 256, (6, 8, 3), dtype=np.uint8),
                                    "rgb8", 1.25, "ego_camera_optical_frame"), qos.SENSOR_QOS),
        "/t/joint_states": (numpy_to_joint_state(names, [0.5, -1.0, 0.02], [0.0, 0.1, 0.0],
                                                 stamp=2.0), qos.SENSOR_QOS),
        "/t/instruction": (_from("std_msgs/msg/String", {"data": "pick up the red cube"}),
                           qos.INSTRUCTION_QOS),
        "/t/estop": (_from("std_msgs/msg/Bool", {"data": True}), qos.ESTOP_QOS),
        "/t/trajectory": (_from("trajectory_msgs/msg/JointTrajectory", {
            "joint_names": names, "points": [
                {"positions": [0.1, 0.2, 0.3], "time_from_start": {"nanosec": 10_000_000}},
                {"positions": [0.2, 0.3, 0.4], "velocities": [1.0, 1.0, 1.0],
                 "time_from_start": {"nanosec": 20_000_000}}]}), qos.COMMAND_QOS),
        "/t/cmd_vel": (_from("geometry_msgs/msg/Twist", {
            "linear": {"x": 0.2, "y": -0.1}, "angular": {"z": 0.5}}), qos.COMMAND_QOS),
        "/t/diagnostics": (_from("diagnostic_msgs/msg/DiagnosticArray", {
            "status": [{"level": b"\x01", "name": "xr1", "message": "late chunk",
                        "values": [{"key": "latency", "value": "0.3"}]}]}), qos.DIAGNOSTICS_QOS),
        "/t/clock": (_from("rosgraph_msgs/msg/Clock", {"clock": {"sec": 5, "nanosec": 7}}),
                     qos.CLOCK_QOS),
        "/t/action_chunk": (chunk, qos.CHUNK_QOS),
        "/t/status": (status, qos.STATUS_QOS),
    }


def _reliability(profile: QoSProfile) -> str:
    return "reliable" if profile.reliability == ReliabilityPolicy.RELIABLE else "best_effort"


def _profile(reliability: str) -> QoSProfile:
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.get_from_short_key(reliability))


def test_every_stack_type_crosses_processes_and_be_writer_never_reaches_reliable_reader(
        ros_node, spawn):
    messages = _stack_messages()
    string = _from("std_msgs/msg/String", {"data": "qos pair"})
    # (writer, reader) reliability pairs on std_msgs/String beyond the stack's own pairs.
    pairs = {"/t/pair/rel_be": ("reliable", "best_effort"),
             "/t/pair/be_be": ("best_effort", "best_effort"),
             "/t/pair/rel_rel": ("reliable", "reliable")}
    blocked = "/t/pair/be_rel"  # best-effort writer, reliable reader: must not match
    spec = [{"topic": t, "type": type_name_of(m), "reliability": _reliability(p)}
            for t, (m, p) in messages.items()]
    spec += [{"topic": t, "type": "std_msgs/msg/String", "reliability": r}
             for t, (_, r) in pairs.items()]
    spec.append({"topic": blocked, "type": "std_msgs/msg/String", "reliability": "reliable"})
    peer = spawn(peer_args("sub", spec), stdin=True)
    peer.wait_line(lambda line: line == "READY", timeout=60)

    pubs = {t: (ros_node.create_publisher(type(m), t, p), m) for t, (m, p) in messages.items()}
    pubs.update({t: (ros_node.create_publisher(type(string), t, _profile(w)), string)
                 for t, (w, _) in pairs.items()})
    blocked_pub = ros_node.create_publisher(type(string), blocked, _profile("best_effort"))

    expected = {t: message_to_dict(m, truncate_length=None) for t, (_, m) in pubs.items()}
    got: dict[str, dict] = {}
    deadline = time.monotonic() + 90
    while set(got) != set(expected) and time.monotonic() < deadline:
        for topic, (pub, msg) in pubs.items():
            if topic not in got:
                pub.publish(msg)
        blocked_pub.publish(string)
        try:
            while True:
                line = peer.lines.get(timeout=0.2)
                record = json.loads(line)
                got.setdefault(record["topic"], record["msg"])
        except queue.Empty:
            pass
    assert set(got) - {blocked} == set(expected), f"never delivered: {set(expected) - set(got)}"
    for topic, msg in expected.items():
        assert got[topic] == json.loads(json.dumps(msg)), topic

    # The matched pairs are matched (counted by the writer); the blocked pair is not.
    assert all(pub.get_subscription_count() == 1 for pub, _ in pubs.values())
    assert blocked_pub.get_subscription_count() == 0
    for _ in range(10):
        blocked_pub.publish(string)
        time.sleep(0.05)
    time.sleep(1.0)
    peer.stop()
    topics_seen = {json.loads(line)["topic"] for line in peer.all if line.startswith("{")}
    assert blocked not in topics_seen
