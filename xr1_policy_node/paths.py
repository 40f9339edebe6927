"""Where relative paths in configs and on the command line resolve: the working directory,
then the xr1_bringup package share (an installed colcon workspace: `ros2 run` from anywhere),
then this repository. So `config/node.yaml` works from any directory."""

from __future__ import annotations

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
SHARE_PACKAGE = "xr1_bringup"  # installs config/ (params files, robot descriptions)


def _share() -> Path | None:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(SHARE_PACKAGE))
    except (PackageNotFoundError, ValueError, KeyError, OSError):  # no ament environment
        return None


def resolve_path(path: str) -> str:
    """The first existing of cwd/path, share/path, repo/path; the repo's when none exists (so
    the error names a real place)."""
    p = Path(path)
    if not path or p.is_absolute() or p.exists():
        return path
    share = _share()
    for root in ([share] if share else []) + [REPO_ROOT]:
        if (root / p).exists():
            return str(root / p)
    return str(REPO_ROOT / p)
