"""xr1_policy_node.model imports each name on first use: a worker serving a scripted policy
(most of the node tests, and a robot's dry rehearsal) never imports torch."""

import subprocess
import sys


def _run(code: str) -> str:
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_a_scripted_worker_loads_without_torch_and_every_name_resolves():
    out = _run(
        "import sys\n"
        "from xr1_policy_node.runtime.jobs import JobRunner, PolicySpec\n"
        "from xr1_policy_node.kinematics.names import ROBOT_YAML\n"
        "r = JobRunner(PolicySpec(ROBOT_YAML, scripted='wave'))\n"
        "print(r.source, 'torch' in sys.modules, 'transformers' in sys.modules)\n"
        "import xr1_policy_node.model as m\n"
        "print(all(getattr(m, n) is not None for n in m.__all__), 'torch' in sys.modules)\n"
        "print(sorted(m.__all__) == sorted(m._MODULE_OF) and set(m.__all__) <= set(dir(m)))\n")
    assert out.splitlines() == ["scripted:wave False False", "True True", "True"]


def test_an_unknown_name_is_an_attribute_error():
    out = _run("import xr1_policy_node.model as m\n"
               "try:\n    m.NoSuchThing\nexcept AttributeError as e:\n    print(e)\n")
    assert "has no attribute 'NoSuchThing'" in out
