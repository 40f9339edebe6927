"""xr1_msgs_py.plan: planned and executed EE paths as Path / MarkerArray, as RViz and Foxglove
read them (frames, stamps, the committed prefix apart from the new part, path lengths)."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from xr1_msgs_py.plan import (
    ArmPlan,
    PlanView,
    executed_path_msg,
    matrix_to_quat_xyzw,
    plan_markers,
    plan_path_msg,
)
from xr1_msgs_py.stamps import stamp_to_sec


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _line(h: int, y: float) -> np.ndarray:
    T = np.tile(np.eye(4), (h, 1, 1))
    T[:, 0, 3] = np.linspace(0.3, 0.5, h)
    T[:, 1, 3] = y
    T[:, 2, 3] = 0.8
    for i in range(h):
        T[i, :3, :3] = _rot_z(0.1 * i)
    return T


def _view(h: int = 12, prefix: int = 4, start: int = 2) -> PlanView:
    closed = np.arange(h) >= h // 2
    return PlanView(chunk_id=7, episode_id=2, stamp=100.25, step_dt=1 / 30,
                    arms={"left": ArmPlan(_line(h, 0.2), closed),
                          "right": ArmPlan(_line(h, -0.2), ~closed)},
                    prefix_length=prefix, start_index=start)


def _by_ns(arr: MarkerArray) -> dict[str, Marker]:
    return {m.ns: m for m in arr.markers if m.action == Marker.ADD}


def test_plan_path_has_every_action_in_the_base_frame_stamped_when_due():
    view = _view()
    msg = plan_path_msg(view, "left", "robot1/base_link")
    assert msg.header.frame_id == "robot1/base_link"
    assert stamp_to_sec(msg.header.stamp) == pytest.approx(100.25, abs=1e-9)
    assert len(msg.poses) == 12
    for i, ps in enumerate(msg.poses):
        assert ps.header.frame_id == "robot1/base_link"
        assert stamp_to_sec(ps.header.stamp) == pytest.approx(100.25 + i / 30, abs=1e-9)
        T = view.arms["left"].ee[i]
        assert (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z) == pytest.approx(
            tuple(T[:3, 3]))
        q = ps.pose.orientation  # rotation about z by 0.1 i
        assert (q.x, q.y, q.z, q.w) == pytest.approx((0, 0, np.sin(0.05 * i), np.cos(0.05 * i)))
    # what goes on the wire reads back the same
    back = deserialize_message(serialize_message(msg), type(msg))
    assert len(back.poses) == 12 and back.header.frame_id == "robot1/base_link"


@pytest.mark.parametrize("seed", range(5))
def test_quaternion_of_any_rotation(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    got = np.array(matrix_to_quat_xyzw(R))
    assert got[3] >= 0
    assert np.allclose(got, q * np.sign(w), atol=1e-12)


def test_markers_mark_the_committed_prefix_apart_and_join_the_new_part():
    view = _view(h=12, prefix=4)
    arr = plan_markers(view)
    assert arr.markers[0].action == Marker.DELETEALL  # the previous chunk's markers go
    ms = _by_ns(arr)
    for arm in ("left", "right"):
        committed, new = ms[f"{arm}/committed"], ms[f"{arm}/new"]
        assert committed.type == new.type == Marker.LINE_STRIP
        assert len(committed.points) == 4 and len(new.points) == 12 - 4 + 1
        assert committed.points[-1] == new.points[0]  # the two parts meet at the prefix's end
        assert committed.scale.x > new.scale.x
        assert (committed.color.r, committed.color.g, committed.color.b) != (
            new.color.r, new.color.g, new.color.b)
        assert new.points[-1].x == pytest.approx(view.arms[arm].ee[-1][0, 3])
        assert ms[f"{arm}/start"].pose.position == committed.points[2]  # start_index 2
    # unique (ns, id): RViz replaces a marker with the same pair
    keys = [(m.ns, m.id) for m in arr.markers if m.action == Marker.ADD]
    assert len(keys) == len(set(keys))
    for m in arr.markers:
        assert m.header.frame_id == "base_link"
        assert stamp_to_sec(m.header.stamp) == pytest.approx(100.25, abs=1e-9)
    assert "chunk 7" in ms["label"].text and "prefix 4/12" in ms["label"].text


def test_gripper_marks_are_red_where_closed_and_green_where_open():
    view = _view(h=10)
    ms = _by_ns(plan_markers(view))
    grip = ms["left/gripper"]
    assert grip.type == Marker.SPHERE_LIST and len(grip.points) == len(grip.colors) == 10
    closed = view.arms["left"].closed
    assert [c.r > c.g for c in grip.colors] == list(closed)
    assert [c.r > c.g for c in ms["right/gripper"].colors] == list(~closed)


def test_no_prefix_draws_the_whole_plan_as_new():
    ms = _by_ns(plan_markers(_view(h=8, prefix=0)))
    assert "left/committed" not in ms
    assert len(ms["left/new"].points) == 8


def test_a_layout_without_gripper_draws_no_gripper_marks():
    view = PlanView(1, 1, 5.0, 0.1, {"left": ArmPlan(_line(5, 0.1))}, prefix_length=2)
    ms = _by_ns(plan_markers(view))
    assert "left/gripper" not in ms and len(ms["left/new"].points) == 4


def test_executed_path_is_stamped_with_its_newest_sample():
    poses = _line(6, 0.0)
    stamps = [10.0 + 0.1 * i for i in range(6)]
    msg = executed_path_msg(poses, stamps)
    assert msg.header.frame_id == "base_link"
    assert stamp_to_sec(msg.header.stamp) == pytest.approx(10.5)
    assert [stamp_to_sec(p.header.stamp) for p in msg.poses] == pytest.approx(stamps)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="expected"):
        executed_path_msg(np.zeros((3, 3, 3)), [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="expected"):
        executed_path_msg(np.zeros((3, 4, 4)), [0.0])
