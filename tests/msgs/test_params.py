"""Typed params files: loading, the errors that name file / key / type, ROS declaration."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
import rclpy

from xr1_msgs_py.params import ParamsError, declare_params, from_dict, load_params


@dataclass(frozen=True)
class Topics:
    ego: str = "/camera/ego/image_raw"
    extra: tuple[str, ...] = ()


@dataclass(frozen=True)
class Limits:
    max_speed: float = 0.5
    gains: tuple[float, ...] = (1.0, 2.0)


@dataclass(frozen=True)
class NodeParams:
    control_rate_hz: float = field(default=100.0, metadata={"help": "control tick, Hz"})
    horizon: int = 30
    dry_run: bool = True
    checkpoint: str = ""
    topics: Topics = Topics()
    limits: Limits = Limits()

    def __post_init__(self) -> None:
        if self.control_rate_hz <= 0:
            raise ValueError(f"control_rate_hz must be positive, got {self.control_rate_hz}")


@dataclass(frozen=True)
class Required:
    name: str


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "node.yaml"
    path.write_text(text)
    return path


def test_loads_nested_and_dotted_keys_with_defaults(tmp_path):
    path = _write(tmp_path, """
/**:
  ros__parameters:
    dry_run: false
xr1_policy_node:
  ros__parameters:
    control_rate_hz: 50          # an int is fine for a float field
    topics:
      ego: /cam/ego
    topics.extra: [/a, /b]
    limits: {gains: [3, 4.5]}
other_node:
  ros__parameters: {horizon: "not mine"}
""")
    p = load_params(path, "xr1_policy_node", NodeParams)
    assert p == NodeParams(control_rate_hz=50.0, dry_run=False,
                           topics=Topics("/cam/ego", ("/a", "/b")), limits=Limits(0.5, (3.0, 4.5)))
    assert isinstance(p.control_rate_hz, float) and isinstance(p.limits.gains[0], float)
    with pytest.raises(AttributeError):
        p.horizon = 3  # frozen


@pytest.mark.parametrize(("text", "expected"), [
    ("n:\n  ros__parameters: {horizon: 3.5}\n", "key 'horizon': expected int, got float (3.5)"),
    ("n:\n  ros__parameters: {dry_run: 1}\n", "key 'dry_run': expected bool, got int"),
    ("n:\n  ros__parameters: {control_rate_hz: fast}\n", "key 'control_rate_hz': expected float, got str"),
    ("n:\n  ros__parameters: {topics: {ego: 5}}\n", "key 'topics.ego': expected str, got int"),
    ("n:\n  ros__parameters: {limits: {gains: [1, x]}}\n", "key 'limits.gains[1]': expected float"),
    ("n:\n  ros__parameters: {limits: {gains: 2.0}}\n", "key 'limits.gains': expected list of float"),
    ("n:\n  ros__parameters: {topics: /x}\n", "key 'topics': expected a mapping (Topics)"),
    ("n:\n  ros__parameters: {horizn: 3}\n", "unknown key 'horizn' for NodeParams"),
    ("n:\n  ros__parameters: {topics: {ego2: /x}}\n", "unknown key 'topics.ego2'"),
    ("n:\n  ros__parameters: {control_rate_hz: -1.0}\n", "control_rate_hz must be positive"),
    ("n:\n  ros__parameters: {a: [}\n", "bad YAML"),
    ("other:\n  ros__parameters: {}\n", "no section for node 'n'"),
    ("n:\n  horizon: 3\n", "exactly 'ros__parameters'"),
    ("- a\n", "expected a mapping of node names"),
])
def test_bad_files_name_the_file_the_key_and_the_type(tmp_path, text, expected):
    path = _write(tmp_path, text)
    with pytest.raises(ParamsError) as err:
        load_params(path, "n", NodeParams)
    assert expected in str(err.value)
    assert str(path) in str(err.value)


def test_missing_file_and_required_key(tmp_path):
    with pytest.raises(ParamsError, match=r"nope\.yaml: params file not found"):
        load_params(tmp_path / "nope.yaml", "n", NodeParams)
    with pytest.raises(ParamsError, match=r"key 'name' \(str\) is required"):
        load_params(_write(tmp_path, "n:\n  ros__parameters: {}\n"), "n", Required)


def test_unsupported_field_type_is_a_definition_error():
    @dataclass(frozen=True)
    class Bad:
        x: dict = None  # type: ignore[assignment]

    with pytest.raises(TypeError, match="unsupported params field type"):
        from_dict(Bad, {})


def test_declared_as_typed_ros_parameters_and_overrides_apply(ros_node):
    defaults = from_dict(NodeParams, {"limits": {"max_speed": 0.25}})
    node = rclpy.create_node("params_test", cli_args=[
        "--ros-args", "-p", "horizon:=12", "-p", "topics.ego:=/over/ridden",
        "-p", "topics.extra:=[/c]", "-p", "limits.gains:=[0.5]"])
    try:
        got = declare_params(node, defaults)
        assert got == NodeParams(horizon=12, topics=Topics("/over/ridden", ("/c",)),
                                 limits=Limits(0.25, (0.5,)))
        desc = node.describe_parameter("control_rate_hz")
        assert desc.description == "control tick, Hz"
        assert desc.type == rclpy.Parameter.Type.DOUBLE.value
        assert node.get_parameter("limits.max_speed").value == 0.25
        assert node.describe_parameter("topics.extra").type == rclpy.Parameter.Type.STRING_ARRAY.value
        # Typed: setting a string into an int parameter is refused by rclpy.
        result = node.set_parameters([rclpy.Parameter("horizon", value="x")])[0]
        assert not result.successful
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("override", "expected"), [
    ("control_rate_hz:=30", "decimal point"),
    ("horizon:=abc", "key 'horizon': expected int"),
    ("control_rate_hz:=-5.0", "control_rate_hz must be positive"),
])
def test_bad_ros_overrides_raise_params_error(ros_node, override, expected):
    node = rclpy.create_node("params_bad", cli_args=["--ros-args", "-p", override])
    try:
        with pytest.raises(ParamsError, match=expected):
            declare_params(node, NodeParams())
    finally:
        node.destroy_node()
