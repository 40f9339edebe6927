"""One camera table (xr1_msgs_py.topics.CAMERA_TABLE): every name a camera goes by is read from
it, and the names users and other nodes rely on are the ones they were."""

import yaml

from sim_bridge.config import SimConfig
from xr1_msgs_py import topics
from xr1_msgs_py.topics import CAMERA_TABLE
from xr1_policy_node.kinematics import names
from xr1_policy_node.model.config import CAMERAS as MODEL_CAMERAS
from xr1_policy_node.recording.demo_format import CAMERA_TOPICS
from xr1_policy_node.runtime.observation import CAMERA_KEYS


def test_the_public_camera_names_are_unchanged():
    assert [(c.key, c.mjcf, c.topic, c.frame_id, c.info_topic) for c in CAMERA_TABLE] == [
        ("ego", "ego_camera", "camera/ego/image_raw", "ego_camera_optical_frame",
         "camera/ego/camera_info"),
        ("left_wrist", "left_wrist_camera", "camera/left_wrist/image_raw",
         "left_wrist_camera_optical_frame", "camera/left_wrist/camera_info"),
        ("right_wrist", "right_wrist_camera", "camera/right_wrist/image_raw",
         "right_wrist_camera_optical_frame", "camera/right_wrist/camera_info"),
    ]


def test_every_camera_name_is_the_tables():
    keys = tuple(c.key for c in CAMERA_TABLE)
    assert MODEL_CAMERAS == CAMERA_KEYS == keys == tuple(names.CAMERAS)
    assert names.CAMERAS == {c.key: c.mjcf for c in CAMERA_TABLE}
    assert names.CAMERA_FRAME_IDS == {c.key: c.frame_id for c in CAMERA_TABLE}
    assert topics.CAMERAS == {c.key: c.topic for c in CAMERA_TABLE} == SimConfig().camera_topics()
    assert (topics.CAMERA_EGO, topics.CAMERA_LEFT_WRIST, topics.CAMERA_RIGHT_WRIST) == tuple(
        c.topic for c in CAMERA_TABLE)
    assert topics.CAMERA_INFOS == {c.key: c.info_topic for c in CAMERA_TABLE}
    assert CAMERA_TOPICS == {c.key: "/" + c.topic for c in CAMERA_TABLE}
    for c in CAMERA_TABLE:
        assert topics.TYPES[c.topic] == "sensor_msgs/msg/Image"
        assert topics.TYPES[c.info_topic] == "sensor_msgs/msg/CameraInfo"


def test_the_robot_description_lists_the_tables_cameras():
    doc = yaml.safe_load(names.ROBOT_YAML.read_text())
    assert {k: (v["name"], v["frame_id"]) for k, v in doc["cameras"].items()} == {
        c.key: (c.mjcf, c.frame_id) for c in CAMERA_TABLE}
