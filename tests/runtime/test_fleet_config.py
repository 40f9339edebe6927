"""The fleet role's configuration: `robots` from --set and from a params file, validated."""

from __future__ import annotations

import pytest

from xr1_policy_node.__main__ import load_config, parse_args
from xr1_policy_node.runtime.config import NodeConfig


def test_robots_from_the_command_line_and_from_a_params_file(tmp_path):
    cfg = load_config(parse_args(["--role", "fleet", "--set", "robots=[robot1, robot2]",
                                  "--checkpoint", "ckpt"]))
    assert cfg.role == "fleet" and cfg.robots == ("robot1", "robot2")
    assert cfg.batch_window_s == 0.005 and cfg.batch_max_size == 0
    params = tmp_path / "fleet.yaml"
    params.write_text("xr1_policy_node:\n  ros__parameters:\n    role: fleet\n"
                      "    robots: [/site_a/robot1, robot2]\n    batch_window_s: 0.01\n")
    cfg = load_config(parse_args(["--config", str(params)]))
    assert cfg.robots == ("site_a/robot1", "robot2") and cfg.batch_window_s == 0.01


@pytest.mark.parametrize("changes, why", [
    ({"role": "fleet"}, "at least one robot"),
    ({"robots": ("robot1",)}, "only the fleet role"),
    ({"role": "fleet", "robots": ("robot1", "/robot1")}, "unique"),
    ({"role": "fleet", "robots": ("robot 1",)}, "not a valid ROS namespace"),
    ({"role": "fleet", "robots": ("2robot",)}, "not a valid ROS namespace"),
    ({"role": "fleet", "robots": ("a__b",)}, "not a valid ROS namespace"),
    ({"role": "fleet", "robots": ("",)}, "not a valid ROS namespace"),
    ({"role": "fleet", "robots": ("r",), "batch_window_s": -0.001}, "batch_window_s"),
    ({"role": "fleet", "robots": ("r",), "batch_max_size": -1}, "batch_max_size"),
])
def test_invalid_fleets_are_refused_naming_the_field(changes, why):
    with pytest.raises(ValueError, match=why):
        NodeConfig(**changes)


def test_a_bad_robots_value_on_the_command_line_is_refused():
    with pytest.raises(SystemExit, match="robots"):
        load_config(parse_args(["--role", "fleet", "--set", "robots=robot1"]))


def test_device_and_dtype_are_validated_and_a_missing_gpu_is_a_clear_load_error(tmp_path):
    import torch

    from xr1_policy_node.kinematics.names import ROBOT_YAML
    from xr1_policy_node.runtime.jobs import JobRunner, PolicySpec
    from xr1_policy_node.sim_loop.demo import make_tiny_checkpoint

    for bad in ("gpu", "cuda:x", "CUDA"):
        with pytest.raises(ValueError, match="device"):
            NodeConfig(device=bad)
    with pytest.raises(ValueError, match="dtype"):
        NodeConfig(dtype="int8")
    ckpt = make_tiny_checkpoint(str(tmp_path / "tiny"))
    runner = JobRunner(PolicySpec(robot_description=str(ROBOT_YAML), checkpoint=ckpt,
                                  device="auto", dtype="float32"))
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert runner._policy.model.device.type == want
    if not torch.cuda.is_available():
        with pytest.raises(RuntimeError, match="CUDA device"):
            JobRunner(PolicySpec(robot_description=str(ROBOT_YAML), checkpoint=ckpt,
                                 device="cuda:0"))
