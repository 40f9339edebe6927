"""xr1_policy_node.model imports each name on first use: a worker serving a scripted policy
(most of the node tests, and a robot's dry rehearsal) never imports torch."""

import subprocess
import sys

import pytest

import xr1_policy_node.model as model


def test_a_scripted_worker_loads_without_torch_and_a_wrong_checkpoint_fails_before_it():
    code = ("import sys\n"
            "from xr1_policy_node.kinematics.names import ROBOT_YAML\n"
            "from xr1_policy_node.model import Observation, XR1Config\n"
            "from xr1_policy_node.runtime.jobs import JobRunner, PolicySpec\n"
            "r = JobRunner(PolicySpec(ROBOT_YAML, scripted='wave'))\n"
            "print(r.source, 'torch' in sys.modules, 'transformers' in sys.modules)\n"
            "from xr1_policy_node.model import CheckpointError\n"
            "try:\n"
            "    JobRunner(PolicySpec(ROBOT_YAML, checkpoint='/nonexistent/ckpt'))\n"
            "except CheckpointError as e:\n"
            "    print(e, 'torch' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["scripted:wave", "False", "False",
                                   "/nonexistent/ckpt/config.json:", "missing", "False"]


def test_every_exported_name_resolves_and_an_unknown_one_is_an_attribute_error():
    assert sorted(model.__all__) == sorted(model._MODULE_OF)
    for name in model.__all__:
        assert getattr(model, name) is not None and name in dir(model)
    from xr1_policy_node.model.policy import Policy

    assert model.Policy is Policy
    with pytest.raises(AttributeError, match="has no attribute 'NoSuchThing'"):
        model.NoSuchThing  # noqa: B018 - the attribute access is the test
