"""A short bag of every topic the viewer shows, written in-process with the EpisodeRecorder
(the recorder of `recording record`): the robot's URDF and TF (the bridge's TfTree on a joint
wave), three cameras whose picture moves with time, joint states and commands, cmd_vel,
chunks, status and diagnostics, and (optionally) the plan topics of xr1_msgs_py.plan."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

FPS = 10  # camera and joint-state rate of the bag [Hz]
W = H = 96


def camera_frame(key: int, step: int) -> np.ndarray:
    """A gradient background and a bright square that moves with `step` (per camera)."""
    y, x = np.mgrid[0:H, 0:W]
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 0] = (x * 2 + 40 * key) % 256
    img[..., 1] = (y * 2) % 256
    img[..., 2] = 80
    c = (5 + 4 * step) % (W - 20)
    img[30:50, c:c + 20] = (255, 255, 255)
    return img


def write_bag(out: Path, seconds: float = 4.0, plans: bool = True) -> Path:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TransformStamped, Twist
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Header, String
    from tf2_msgs.msg import TFMessage
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from xr1_msgs.msg import ActionChunk, PolicyStatus

    from sim_bridge.tf_tree import Edge, TfTree
    from xr1_msgs_py.plan import ArmPlan, PlanView, executed_path_msg, plan_markers, plan_path_msg
    from xr1_msgs_py.stamps import sec_to_stamp
    from xr1_policy_node.kinematics import RobotDescription, RobotModel
    from xr1_policy_node.kinematics.names import ROBOT_YAML
    from xr1_policy_node.kinematics.urdf import robot_urdf
    from xr1_policy_node.recording import EpisodeRecorder, qos_profile

    desc = RobotDescription.load(ROBOT_YAML)
    model = RobotModel(desc)
    urdf = robot_urdf(desc)
    tree = TfTree(urdf)
    rec = EpisodeRecorder(out, flush_interval_s=0.2)
    names = list(desc.joint_order)
    home = np.array(desc.home, dtype=np.float64)

    def tf_msg(edges, t: float) -> TFMessage:
        msgs = []
        for e in edges:
            tr = TransformStamped(header=Header(stamp=sec_to_stamp(t), frame_id=e.parent),
                                  child_frame_id=e.child)
            tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = (
                float(v) for v in e.translation)
            r = tr.transform.rotation
            r.x, r.y, r.z, r.w = (float(v) for v in e.rotation)
            msgs.append(tr)
        return TFMessage(transforms=msgs)

    def put(topic: str, msg, t: float) -> None:
        assert rec.write(topic, msg, int(round(t * 1e9)))

    # latched as the bridge offers them (as `recording record` stores them): `bag play` offers
    # them transient local again, so a viewer that subscribes late still gets them
    for topic, type_name in (("/robot_description", "std_msgs/msg/String"),
                             ("/tf_static", "tf2_msgs/msg/TFMessage")):
        assert rec.add_topic(topic, type_name, [qos_profile(durability="transient_local", depth=1)])
    put("/robot_description", String(data=urdf), 0.01)
    put("/tf_static", tf_msg(tree.fixed(), 0.01), 0.01)
    put("/instruction", String(data="pick up the red cube"), 0.05)
    history: dict[str, list] = {"left": [], "right": []}
    steps = int(seconds * FPS)
    for step in range(1, steps + 1):
        t = step / FPS
        q = home.copy()
        for k, j in enumerate(names):
            if "arm_joint" in j:
                q[k] += 0.3 * math.sin(2 * math.pi * 0.25 * t + k)
            if j.endswith("_gripper"):
                q[k] = 0.045 + 0.04 * math.sin(2 * math.pi * 0.5 * t)
        pos = dict(zip(names, q.tolist(), strict=True))
        stamp = sec_to_stamp(t)
        header = Header(stamp=stamp)
        put("/joint_states", JointState(header=header, name=names, position=q.tolist()), t)
        put("/tf", tf_msg([Edge("odom", tree.root, (0.02 * t, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
                           *tree.moving(pos)], t), t)
        for key, topic in enumerate(("/camera/ego/image_raw", "/camera/left_wrist/image_raw",
                                     "/camera/right_wrist/image_raw")):
            img = camera_frame(key, step)
            put(topic, Image(header=Header(stamp=stamp, frame_id="cam"), height=H, width=W,
                             encoding="rgb8", step=W * 3, data=img.tobytes()), t)
        cmd = JointTrajectory(header=header, joint_names=names,
                              points=[JointTrajectoryPoint(positions=q.tolist())])
        put("/joint_trajectory_controller/joint_trajectory", cmd, t)
        tw = Twist()
        tw.linear.x, tw.angular.z = 0.02, 0.1 * math.sin(t)
        put("/cmd_vel", tw, t)
        ee = model.ee_poses(q)
        for arm in history:
            history[arm].append((ee[arm], t))
        if step % 3 == 0:  # a chunk: its plan runs ahead of the arm along the same wave
            horizon, dt = 12, 1 / 30
            arms = {}
            for arm in ("left", "right"):
                poses, closed = [], []
                for i in range(horizon):
                    ti = t + i * dt
                    qi = q.copy()
                    for k, j in enumerate(names):
                        if "arm_joint" in j:
                            qi[k] = home[k] + 0.3 * math.sin(2 * math.pi * 0.25 * ti + k)
                    poses.append(model.ee_poses(qi)[arm])
                    closed.append(math.sin(2 * math.pi * 0.5 * ti) < 0)
                arms[arm] = ArmPlan(np.stack(poses), np.array(closed))
            chunk_id = step // 3
            view = PlanView(chunk_id, 1, t, dt, arms, prefix_length=4, start_index=1)
            ch = ActionChunk(header=header, chunk_id=chunk_id, episode_id=1, horizon=horizon,
                             action_dim=1, step_dt=dt, actions=[0.0] * horizon,
                             prefix_length=4, inference_latency=0.08 + 0.01 * (step % 4))
            put("/xr1/action_chunk", ch, t)
            if plans:
                for arm in ("left", "right"):
                    put(f"/xr1/plan/{arm}", plan_path_msg(view, arm), t)
                put("/xr1/plan/markers", plan_markers(view), t)
                for arm in ("left", "right"):
                    recent = [(T, s) for T, s in history[arm] if s >= t - 5.0]
                    put(f"/xr1/executed/{arm}", executed_path_msg(
                        np.stack([T for T, _ in recent]), [s for _, s in recent]), t)
        if step % 5 == 0:
            mode = "DEGRADED" if FPS * 2 <= step < FPS * 3 else "RUNNING"
            st = PolicyStatus(header=header, mode_name=mode, episode_id=1,
                              inference_latency_p50=0.09, end_to_end_latency_p50=0.2,
                              faults=["late_chunk"] if mode == "DEGRADED" else [])
            put("/xr1/status", st, t)
            diag = DiagnosticArray(header=header, status=[DiagnosticStatus(
                name="xr1_policy_node", values=[KeyValue(
                    key="chunk_clock_scale", value="0.6" if mode == "DEGRADED" else "1.0")])])
            put("/diagnostics", diag, t)
    rec.close()
    assert rec.error is None, rec.error
    return Path(out)
