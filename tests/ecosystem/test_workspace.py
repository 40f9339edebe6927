"""ros_ws: package manifests, message definitions, launch files, and a real colcon build.

`ros2` (ros2cli), launch/launch_ros and rosbag2 are not installable here; what can be checked
without them is checked: catkin_pkg validation, dependency names, rosbags parsing of the .msg
files, launch files compiled and their Node actions pointing at real executables, and a
`colcon build --symlink-install` (colcon from PyPI) after which the executables sit where
`ros2 run` looks for them (<prefix>/lib/<package>/<executable>, found via the ament index).
"""

from __future__ import annotations

import ast
import importlib
import os
import py_compile
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from xr1_msgs_py.bag.schema import message_schema

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "ros_ws" / "src"
VENV = Path(sys.prefix)
PACKAGE_XMLS = sorted(SRC.glob("*/package.xml"))
LAUNCH_FILES = sorted(SRC.glob("*/launch/*.launch.py"))
RUN_TARGETS = {"xr1_policy_node": ["xr1_policy_node", "recording"], "sim_bridge": ["sim_bridge"]}


def known_jazzy_packages() -> set[str]:
    """Installed ROS packages (share/*/package.xml of the venv) + the committed list."""
    installed = {p.parent.name for p in VENV.glob("share/*/package.xml")}
    listed = {line.strip() for line in (Path(__file__).parent / "jazzy_packages.txt").read_text()
              .splitlines() if line.strip() and not line.startswith("#")}
    return installed | listed


def test_every_package_xml_validates_and_its_dependencies_exist():
    assert {p.parent.name for p in PACKAGE_XMLS} >= {
        "xr1_msgs", "xr1_bringup", "xr1_policy_node", "sim_bridge", "xr1_msgs_py"}
    workspace = {p.parent.name for p in PACKAGE_XMLS}
    known = known_jazzy_packages() | workspace
    for path in PACKAGE_XMLS:
        pkg = parse_package(path)
        pkg.validate()  # raises InvalidPackage (names, versions, maintainer e-mails, ...)
        assert pkg.package_format == 3 and pkg.name == path.parent.name
        assert pkg.get_build_type() in ("ament_python", "ament_cmake")
        deps = (pkg.build_depends + pkg.buildtool_depends + pkg.exec_depends
                + pkg.build_export_depends + pkg.test_depends)
        unknown = sorted({d.name for d in deps} - known)
        assert not unknown, f"{path}: not Jazzy packages (nor in the workspace): {unknown}"


def test_ament_python_packages_point_at_the_one_copy_of_the_code():
    for pkg, _ in RUN_TARGETS.items():
        link = SRC / pkg / pkg
        assert link.is_symlink() and link.resolve() == REPO / pkg
    assert (SRC / "xr1_bringup" / "config").resolve() == REPO / "config"


def test_msg_files_parse_with_rosbags_and_match_the_installed_hashes():
    store = get_typestore(Stores.ROS2_JAZZY)
    msgs = sorted(SRC.glob("*/msg/*.msg"))
    assert {m.stem for m in msgs} >= {"ActionChunk", "PolicyStatus"}
    for msg in msgs:
        name = f"{msg.parent.parent.name}/msg/{msg.stem}"
        types = get_types_from_msg(msg.read_text(), name)
        assert name in types and types[name][1], name  # fields were parsed
        store.register(types)
    for msg in msgs:
        name = f"{msg.parent.parent.name}/msg/{msg.stem}"
        installed = message_schema(name).type_hash  # from share/xr1_msgs/msg/*.json
        assert installed and store.hash_rihs01(name) == installed, name


def _node_calls(path: Path) -> list[dict[str, object]]:
    """Constant keyword arguments (package=, executable=, ...) of every Node(...) call."""
    calls = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call) and getattr(node.func, "id", "") == "Node":
            kw = {k.arg: k.value for k in node.keywords}
            calls.append({k: v.value for k, v in kw.items() if isinstance(v, ast.Constant)})
    return calls


def _console_scripts(pkg: str) -> dict[str, str]:
    """name -> 'module:function' of a workspace setup.py (read statically)."""
    scripts = {}
    for node in ast.walk(ast.parse((SRC / pkg / "setup.py").read_text())):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and " = " in node.value:
            name, target = node.value.split(" = ")
            if ":" in target:
                scripts[name.strip()] = target.strip()
    return scripts


def test_launch_files_compile_and_start_real_executables(tmp_path):
    assert {p.name for p in LAUNCH_FILES} == {
        "sim.launch.py", "policy.launch.py", "split_inference.launch.py", "fleet.launch.py"}
    for path in LAUNCH_FILES:
        py_compile.compile(str(path), cfile=str(tmp_path / (path.name + "c")), doraise=True)
        calls = _node_calls(path)
        assert calls, path
        for call in calls:
            scripts = _console_scripts(call["package"])
            assert call["executable"] in scripts, (path.name, call)
            module, func = scripts[call["executable"]].split(":")
            assert callable(getattr(importlib.import_module(module), func)), (module, func)
    # Every params file the launch files default to exists in config/.
    for name in ("sim.yaml", "node.yaml"):
        assert (SRC / "xr1_bringup" / "config" / name).is_file()


def test_launch_descriptions_build():
    pytest.importorskip("launch", reason="ROS 2 launch is not installable from PyPI; "
                        "run on a Jazzy machine (docs/ROS.md)")
    pytest.importorskip("launch_ros", reason="launch_ros is not installable from PyPI")
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument

    for path in LAUNCH_FILES:
        spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        desc = module.generate_launch_description()
        assert isinstance(desc, LaunchDescription)
        assert any(isinstance(e, DeclareLaunchArgument) for e in desc.entities)


@pytest.mark.skipif(shutil.which("colcon", path=str(VENV / "bin")) is None,
                    reason="colcon is not installed (pip install -e '.[dev]')")
def test_colcon_build_installs_what_ros2_run_and_ros2_launch_find(tmp_path):
    env = dict(os.environ, PATH=f"{VENV / 'bin'}:{os.environ['PATH']}",
               AMENT_PREFIX_PATH=str(VENV), CMAKE_PREFIX_PATH=str(VENV))
    install = tmp_path / "install"
    # xr1_msgs is already built into the venv prefix by `make setup`; building it again with
    # CMake costs ~20 s here and is covered by the msgs tests.
    build = subprocess.run(
        [str(VENV / "bin" / "colcon"), "--log-base", str(tmp_path / "log"), "build",
         "--base-paths", str(SRC), "--build-base", str(tmp_path / "build"),
         "--install-base", str(install), "--symlink-install", "--packages-ignore", "xr1_msgs"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr

    def sourced(cmd: str) -> subprocess.CompletedProcess:
        return subprocess.run(["bash", "-c", f". {install}/setup.sh && {cmd}"], cwd=tmp_path,
                              env=env, capture_output=True, text=True, timeout=120)

    probe = sourced(f"{VENV}/bin/python -c \"import sys; from pathlib import Path; "
                    "from ament_index_python.packages import get_package_prefix, "
                    "get_package_share_directory as share; import xr1_policy_node, sim_bridge; "
                    "print(get_package_prefix('xr1_policy_node')); print(get_package_prefix('sim_bridge')); "
                    "print(share('xr1_bringup')); print(Path(xr1_policy_node.__file__).resolve()); "
                    "print(Path(sim_bridge.__file__).resolve())\"")
    assert probe.returncode == 0, probe.stderr
    node_prefix, bridge_prefix, bringup_share, node_file, bridge_file = probe.stdout.split()
    assert Path(node_file) == REPO / "xr1_policy_node" / "__init__.py"  # one copy of the code
    assert Path(bridge_file) == REPO / "sim_bridge" / "__init__.py"
    prefixes = {"xr1_policy_node": node_prefix, "sim_bridge": bridge_prefix}
    for pkg, executables in RUN_TARGETS.items():
        for exe in executables:  # what `ros2 run pkg exe` executes
            path = Path(prefixes[pkg]) / "lib" / pkg / exe
            assert os.access(path, os.X_OK), path
            out = sourced(f"{path} --help")
            assert out.returncode == 0 and "usage:" in out.stdout, out.stdout + out.stderr
    share = Path(bringup_share)
    for launch in LAUNCH_FILES:
        assert (share / "launch" / launch.name).resolve() == launch.resolve()
    for name in ("node.yaml", "sim.yaml"):
        assert (share / "config" / name).read_bytes() == (REPO / "config" / name).read_bytes()
