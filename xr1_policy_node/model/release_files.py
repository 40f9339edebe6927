"""Read the Xiaomi-Robotics-1 release's files without running any of their code.

* `model_states.pt` / `mp_rank_00_model_states.pt`: `torch.save({"module": state_dict})`. Read
  only with torch's restricted unpickler (`weights_only=True`: tensors and plain containers;
  a pickle that names anything else is refused) and memory-mapped, so a 10 GB file costs
  page cache, not a copy.
* `config.py`: an mmengine Python config. Parsed with `ast`, never executed or imported; only
  literal assignments (numbers, strings, lists, tuples, dicts, `dict(...)` calls, names of
  earlier literal assignments) can be read. A value we need that is not literal is an error.
"""

from __future__ import annotations

import ast
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import torch

RUN_WEIGHTS = Path("last.ckpt/checkpoint/mp_rank_00_model_states.pt")
HUB_WEIGHTS = "model_states.pt"
RUN_CONFIG = "config.py"
KEY_PREFIX = "model."
STATS_PATH = ("data", "params", "train_datasets")


class ReleaseFileError(ValueError):
    """A release file is missing, corrupt, unsafe or not what the release writes."""


def read_state_dict(path: Path) -> dict[str, torch.Tensor]:
    """The `module` state dict of a release .pt, keys without the `model.` prefix (mmap'd)."""
    if not path.is_file():
        raise ReleaseFileError(f"{path}: missing")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ReleaseFileError(f"{path}: refused: it holds objects other than tensors and plain "
                               f"containers, which are never unpickled here ({first})") from e
    except (RuntimeError, EOFError, OSError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ReleaseFileError(f"{path}: truncated or corrupt torch file ({first})") from e
    if not isinstance(obj, dict) or not isinstance(obj.get("module"), dict):
        raise ReleaseFileError(f"{path}: expected {{'module': state_dict}} as the release saves it, "
                               f"got {type(obj).__name__} with keys {sorted(obj)[:5] if isinstance(obj, dict) else '-'}")
    out: dict[str, torch.Tensor] = {}
    for key, value in obj["module"].items():
        if not isinstance(key, str) or not key.startswith(KEY_PREFIX):
            raise ReleaseFileError(f"{path}: key {key!r} lacks the release's {KEY_PREFIX!r} prefix")
        if not isinstance(value, torch.Tensor):
            raise ReleaseFileError(f"{path}: {key} is a {type(value).__name__}, not a tensor")
        out[key[len(KEY_PREFIX):]] = value
    if not out:
        raise ReleaseFileError(f"{path}: the state dict is empty")
    return out


class _Literals(ast.NodeVisitor):
    """Evaluates literal expressions; names resolve to earlier literal assignments."""

    def __init__(self, path: Path, env: dict[str, Any]) -> None:
        self.path, self.env = path, env

    def value(self, node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [self.value(e) for e in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise self._bad(node, "a ** expansion")
            return {self.value(k): self.value(v) for k, v in zip(node.keys, node.values, strict=True)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = self.value(node.operand)
            if not isinstance(v, (int, float)):
                raise self._bad(node, "a sign on a non-number")
            return -v if isinstance(node.op, ast.USub) else v
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict"
                and not node.args and all(k.arg for k in node.keywords)):
            return {k.arg: self.value(k.value) for k in node.keywords}
        if isinstance(node, ast.Name) and node.id in self.env:
            return self.env[node.id]
        raise self._bad(node, type(node).__name__)

    def _bad(self, node: ast.AST, what: str) -> ReleaseFileError:
        return ReleaseFileError(f"{self.path}:{getattr(node, 'lineno', '?')}: not a literal ({what}); "
                                "config.py is parsed, never run, so the values xr1 reads must be literals")


def read_config(path: Path) -> dict[str, Any]:
    """Top-level literal assignments of an mmengine config.py -> {name: value}.

    Non-literal assignments are kept as errors, raised only if their value is asked for.
    """
    if not path.is_file():
        raise ReleaseFileError(f"{path}: missing")
    try:
        tree = ast.parse(path.read_text(), filename=str(path))
    except (SyntaxError, UnicodeDecodeError, ValueError) as e:
        raise ReleaseFileError(f"{path}: not parseable Python ({e})") from e
    env: dict[str, Any] = {}
    ev = _Literals(path, env)
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name):
            name = stmt.targets[0].id
            try:
                env[name] = ev.value(stmt.value)
            except ReleaseFileError as e:
                env[name] = e
    return env


def lookup(cfg: dict[str, Any], keys: tuple[str, ...], path: Path) -> Any:
    node: Any = cfg
    for i, k in enumerate(keys):
        if isinstance(node, ReleaseFileError):
            raise node
        if not isinstance(node, dict) or k not in node:
            raise ReleaseFileError(f"{path}: {'.'.join(keys[:i + 1])} not found")
        node = node[k]
    if isinstance(node, ReleaseFileError):
        raise node
    return node


def read_stats(path: Path, horizon: int, dim: int, state_dim: int) -> dict[str, np.ndarray]:
    """The action mean/std (H, D) and state q01/q99 (1, S) literals of a run's config.py."""
    cfg = read_config(path)
    ds = lookup(cfg, STATS_PATH, path)
    want = {"mean": (horizon, dim), "std": (horizon, dim), "q01": (1, state_dim), "q99": (1, state_dim)}
    out = {}
    for name, shape in want.items():
        if not isinstance(ds, dict) or name not in ds:
            raise ReleaseFileError(f"{path}: {'.'.join(STATS_PATH)}.{name} not found")
        try:
            arr = np.asarray(ds[name], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ReleaseFileError(f"{path}: {'.'.join(STATS_PATH)}.{name} is not numeric ({e})") from e
        if arr.shape != shape:
            raise ReleaseFileError(f"{path}: {'.'.join(STATS_PATH)}.{name} has shape {arr.shape}, "
                                   f"the weights need {shape}")
        if not np.all(np.isfinite(arr)):
            raise ReleaseFileError(f"{path}: {'.'.join(STATS_PATH)}.{name} has non-finite values")
        out[name] = arr
    return out
