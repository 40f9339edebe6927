"""config/rviz/xr1.rviz: a YAML file rviz2 loads, whose displays subscribe to the stack's own
topics (a renamed topic would leave a display silently empty)."""

from pathlib import Path

import yaml

from xr1_msgs_py import qos, topics

RVIZ = Path(__file__).resolve().parents[2] / "config/rviz/xr1.rviz"


def test_rviz_config_shows_the_plan_topics_with_the_robot():
    cfg = yaml.safe_load(RVIZ.read_text())
    vm = cfg["Visualization Manager"]
    assert vm["Global Options"]["Fixed Frame"] == "odom"
    shown = {}
    for d in vm["Displays"]:
        topic = d.get("Topic", d.get("Description Topic", {})).get("Value")
        if topic:
            shown[topic] = d["Class"]
    want = {"/" + t: "rviz_default_plugins/Path"
            for t in (*topics.PLAN_PATHS.values(), *topics.EXECUTED_PATHS.values())}
    want["/" + topics.PLAN_MARKERS] = "rviz_default_plugins/MarkerArray"
    want["/" + topics.ROBOT_DESCRIPTION] = "rviz_default_plugins/RobotModel"
    want["/" + topics.CAMERA_EGO] = "rviz_default_plugins/Image"
    assert shown == want
    for d in vm["Displays"]:
        if "Topic" in d:  # each display's QoS matches what its topic is published with
            topic = d["Topic"]["Value"].lstrip("/")
            rel = qos.QOS_BY_TOPIC[topic].reliability.name.replace("_", " ").title()
            assert d["Topic"]["Reliability Policy"] == rel, topic
