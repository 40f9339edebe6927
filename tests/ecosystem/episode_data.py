"""A deterministic xr1 episode: what step i publishes on each topic (messages and expectations).

Shared by the publisher process (builds rclpy messages) and the tests (check what rosbags read
back), so both sides agree without hard-coding numbers.
"""

from __future__ import annotations

import numpy as np

CAMERA = "/camera/ego/image_raw"
JOINTS = "/joint_states"
INSTRUCTION = "/instruction"
CHUNK = "/xr1/action_chunk"
COMMAND = "/joint_trajectory_controller/joint_trajectory"
CMD_VEL = "/cmd_vel"
STATUS = "/xr1/status"
DIAGNOSTICS = "/diagnostics"
TOPICS = [CAMERA, JOINTS, INSTRUCTION, CHUNK, COMMAND, CMD_VEL, STATUS, DIAGNOSTICS]
TYPES = {
    CAMERA: "sensor_msgs/msg/Image", JOINTS: "sensor_msgs/msg/JointState",
    INSTRUCTION: "std_msgs/msg/String", CHUNK: "xr1_msgs/msg/ActionChunk",
    COMMAND: "trajectory_msgs/msg/JointTrajectory", CMD_VEL: "geometry_msgs/msg/Twist",
    STATUS: "xr1_msgs/msg/PolicyStatus", DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}
JOINT_NAMES = ["torso_lift", "waist_yaw", "left_arm_joint1", "left_arm_joint2", "right_arm_joint1"]
H, D = 6, 19
WIDTH, HEIGHT = 32, 24


def topics_at(step: int) -> list[str]:
    """Topics step `step` publishes on (some topics run slower than the control step)."""
    out = [CAMERA, JOINTS, COMMAND, CMD_VEL]
    if step % 10 == 0:
        out += [INSTRUCTION, DIAGNOSTICS]
    if step % 5 == 0:
        out += [CHUNK, STATUS]
    return out


def stamp(step: int) -> tuple[int, int]:
    return 100 + step // 30, (step % 30) * 33_333_333


def image_bytes(step: int) -> bytes:
    return ((np.arange(WIDTH * HEIGHT * 3) + 7 * step) % 251).astype(np.uint8).tobytes()


def joint_positions(step: int) -> list[float]:
    t = step / 30.0
    return [float(0.1 * np.sin(t + k)) for k in range(len(JOINT_NAMES))]


def chunk_actions(step: int) -> np.ndarray:
    return (np.arange(H * D, dtype=np.float32) * 1e-3 + step).astype(np.float32)


def status_latency(step: int) -> float:
    return 0.02 + 0.001 * (step % 7)


def build(step: int, topic: str):
    """The rclpy message step `step` publishes on `topic` (imports ROS: publisher side)."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Header, String
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from xr1_msgs.msg import ActionChunk, PolicyStatus

    sec, nsec = stamp(step)
    header = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=f"step{step}")
    if topic == CAMERA:
        return Image(header=header, height=HEIGHT, width=WIDTH, encoding="rgb8",
                     step=WIDTH * 3, data=image_bytes(step))
    if topic == JOINTS:  # velocity/effort empty on purpose (rclpy pads that serialisation)
        return JointState(header=header, name=JOINT_NAMES, position=joint_positions(step))
    if topic == INSTRUCTION:
        return String(data=f"pick up the red cube #{step}")
    if topic == CHUNK:
        return ActionChunk(header=header, chunk_id=step, episode_id=1, horizon=H, action_dim=D,
                           step_dt=1 / 30, actions=chunk_actions(step).tolist(),
                           layout_version="v1", prefix_length=2,
                           reference_state=JointState(header=header, name=JOINT_NAMES,
                                                      position=joint_positions(step)),
                           source="test_publisher", inference_latency=status_latency(step))
    if topic == COMMAND:
        point = JointTrajectoryPoint(positions=joint_positions(step))
        return JointTrajectory(header=header, joint_names=JOINT_NAMES, points=[point])
    if topic == CMD_VEL:
        msg = Twist()
        msg.linear.x = 0.001 * step
        return msg
    if topic == STATUS:
        return PolicyStatus(header=header, mode=2, mode_name="RUNNING", instruction="pick",
                            episode_id=1, chunk_id=step, chunks_received=step // 5,
                            clamps_total=step // 20, commands_published=step,
                            preprocess_latency_p50=0.002, preprocess_latency_p99=0.004,
                            inference_latency_p50=status_latency(step),
                            inference_latency_p99=status_latency(step) * 1.5,
                            end_to_end_latency_p50=status_latency(step) + 0.01,
                            end_to_end_latency_p99=status_latency(step) * 2,
                            faults=[] if step % 20 else ["late_chunk"])
    if topic == DIAGNOSTICS:
        return DiagnosticArray(header=header, status=[DiagnosticStatus(
            level=b"\x00", name="xr1_policy_node", message=f"ok {step}",
            values=[KeyValue(key="step", value=str(step))])])
    raise KeyError(topic)


def check(step: int, topic: str, msg) -> None:
    """Assert that `msg` (as rosbags deserialised it) is what step `step` published."""
    sec, nsec = stamp(step)
    if topic not in (INSTRUCTION, CMD_VEL):
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nsec), (topic, step)
        assert msg.header.frame_id == f"step{step}", (topic, step)
    if topic == CAMERA:
        assert (msg.height, msg.width, msg.encoding) == (HEIGHT, WIDTH, "rgb8")
        assert bytes(msg.data) == image_bytes(step)
    elif topic == JOINTS:
        assert list(msg.name) == JOINT_NAMES
        np.testing.assert_array_equal(msg.position, joint_positions(step))
        assert len(msg.velocity) == 0 and len(msg.effort) == 0
    elif topic == INSTRUCTION:
        assert msg.data == f"pick up the red cube #{step}"
    elif topic == CHUNK:
        assert (msg.chunk_id, msg.horizon, msg.action_dim, msg.prefix_length) == (step, H, D, 2)
        np.testing.assert_array_equal(np.asarray(msg.actions, np.float32), chunk_actions(step))
        np.testing.assert_array_equal(msg.reference_state.position, joint_positions(step))
        assert msg.source == "test_publisher"
    elif topic == COMMAND:
        assert list(msg.joint_names) == JOINT_NAMES
        np.testing.assert_array_equal(msg.points[0].positions, joint_positions(step))
    elif topic == CMD_VEL:
        assert msg.linear.x == 0.001 * step
    elif topic == STATUS:
        assert (msg.chunk_id, msg.mode, msg.mode_name) == (step, 2, "RUNNING")
        assert msg.inference_latency_p50 == status_latency(step)
        assert list(msg.faults) == ([] if step % 20 else ["late_chunk"])
    elif topic == DIAGNOSTICS:
        assert msg.status[0].message == f"ok {step}"
        assert (msg.status[0].values[0].key, msg.status[0].values[0].value) == ("step", str(step))
