"""ament_python package of launch files; `config/` is a symlink to the repository's config/
(one copy of the params files), installed to share/xr1_bringup/config."""

import os
from glob import glob
from pathlib import Path

from setuptools import setup

PACKAGE = "xr1_bringup"


def tree(src: str, dst: str) -> list[tuple[str, list[str]]]:
    """data_files entries copying directory `src` (following symlinks) to share/.../dst."""
    out = []
    for d, _, files in os.walk(src, followlinks=True):
        if files and "__pycache__" not in d:
            rel = Path(d).relative_to(src)
            out.append((str(Path("share", PACKAGE, dst, rel)), [str(Path(d, f)) for f in files]))
    return out


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/launch", sorted(glob("launch/*.launch.py"))),
        *tree("config", "config"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="xr1 maintainers",
    maintainer_email="xr1-maintainers@example.com",
    description="Launch files and parameters of the xr1 stack.",
    license="Apache-2.0",
)
