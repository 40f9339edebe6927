"""ament_python wrapper: installs the repository's top-level `sim_bridge` package (a symlink here,
one copy of the code) so that `ros2 run sim_bridge ...` works after `colcon build --symlink-install`."""

import os
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "sim_bridge"
HERE = Path(__file__).parent


def package_data(name: str) -> list[str]:
    """Every non-Python file of the package (assets, presets, YAML), following the symlink."""
    root = HERE / name
    return [str(Path(d, f).relative_to(root)) for d, _, files in os.walk(root, followlinks=True)
            if "__pycache__" not in d for f in files if not f.endswith((".py", ".pyc"))]


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    package_data={PACKAGE: package_data(PACKAGE)},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="xr1 maintainers",
    maintainer_email="xr1-maintainers@example.com",
    description="MuJoCo stand-in robot for xr1: cameras, joint states, clock; applies joint trajectory and base velocity commands.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_bridge = sim_bridge.__main__:main",
        ],
    },
)
