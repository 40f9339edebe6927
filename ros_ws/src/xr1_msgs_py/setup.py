"""ament_python wrapper: installs the repository's top-level `xr1_msgs_py` package (a symlink here,
one copy of the code) so that `ros2 run xr1_msgs_py ...` works after `colcon build --symlink-install`."""

import os
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "xr1_msgs_py"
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
    description="numpy conversions, QoS profiles, topic names and typed parameters for the xr1 messages; topic CLI.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "xr1_topic = xr1_msgs_py.__main__:main",
        ],
    },
)
