"""Per-robot-type normalisation stats, where the release keeps them, read as data.

One robot type's entry (the release's data config layout, `data.params.train_datasets`):

    {"mean": [[...] x D] x H, "std": (H, D), "q01": [S] or [[S]], "q99": (S,) or (1, S)}

or the same split by what it normalises:

    {"action": {"mean": (H, D), "std": (H, D)}, "state": {"q01": (S,), "q99": (S,)}}

A robot table is an object whose every entry is one of those, keyed by robot type (the
`robot_type` / `task_id` the release's client passes to `decode_action`). In a hub folder the
table is looked for in `processor_config.json` and `preprocessor_config.json`, at any depth
(for example under `norm_stats`); `--stats FILE` takes a JSON or YAML file holding a table, one
entry, or a data config around one, or a run's mmengine `config.py` (parsed, never run).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .release_files import ReleaseFileError, read_stats

ACTION_KEYS, STATE_KEYS = ("mean", "std"), ("q01", "q99")
MAX_DEPTH = 6
DATA_CONFIG_KEY = "train_datasets"  # the release's data config: one entry there, not a robot type


class StatsError(ValueError):
    """No usable stats, an ambiguous choice, or stats of the wrong shape; names the file."""


def _flat(entry: Any) -> dict[str, Any] | None:
    """{mean, std, q01, q99} of one robot type's entry, None if it is not one."""
    if not isinstance(entry, dict):
        return None
    if all(k in entry for k in ACTION_KEYS + STATE_KEYS):
        return {k: entry[k] for k in ACTION_KEYS + STATE_KEYS}
    act, st = entry.get("action"), entry.get("state")
    if isinstance(act, dict) and isinstance(st, dict) and all(k in act for k in ACTION_KEYS) \
            and all(k in st for k in STATE_KEYS):
        return {**{k: act[k] for k in ACTION_KEYS}, **{k: st[k] for k in STATE_KEYS}}
    return None


def find_stats(doc: Any, path: str = "") -> tuple[str, dict[str, dict[str, Any]] | dict[str, Any]] | None:
    """(where, table) for the first robot table in `doc`, or (where, entry) for a lone entry."""
    def walk(node: Any, where: str, depth: int):
        if depth > MAX_DEPTH or not isinstance(node, dict):
            return None
        if _flat(node) is not None:
            return where, _flat(node)
        if node and set(node) != {DATA_CONFIG_KEY} and all(_flat(v) is not None for v in node.values()):
            return where, {str(k): _flat(v) for k, v in node.items()}
        for k, v in node.items():
            found = walk(v, f"{where}.{k}" if where else str(k), depth + 1)
            if found is not None:
                return found
        return None
    return walk(doc, path, 0)


def _is_table(found: dict[str, Any]) -> bool:
    return not all(k in found for k in ACTION_KEYS + STATE_KEYS)


def _checked(entry: dict[str, Any], source: str, horizon: int, dim: int, state_dim: int) -> dict[str, np.ndarray]:
    want = {"mean": (horizon, dim), "std": (horizon, dim), "q01": (1, state_dim), "q99": (1, state_dim)}
    out = {}
    for name, shape in want.items():
        try:
            arr = np.asarray(entry[name], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise StatsError(f"{source}.{name} is not numeric ({e})") from e
        if name in STATE_KEYS and arr.ndim == 1:
            arr = arr[None]
        if arr.shape != shape:
            raise StatsError(f"{source}.{name} has shape {arr.shape}, the weights need {shape}")
        if not np.all(np.isfinite(arr)):
            raise StatsError(f"{source}.{name} has non-finite values")
        out[name] = arr
    if np.any(out["std"] < 0) or np.any(out["q99"] < out["q01"]):
        raise StatsError(f"{source}: a negative std or q99 < q01")
    return out


def choose(table: dict[str, dict[str, Any]], robot_type: str | None, source: str) -> str:
    types = sorted(table)
    if robot_type is None:
        if len(types) == 1:
            return types[0]
        raise StatsError(f"{source}: stats for {len(types)} robot types {types}: pick one with --robot-type")
    if robot_type not in table:
        raise StatsError(f"{source}: no stats for robot type {robot_type!r}; it has {types}")
    return robot_type


def read_stats_file(path: Path, robot_type: str | None, horizon: int, dim: int,
                    state_dim: int) -> tuple[dict[str, np.ndarray], str | None, str]:
    """(stats, robot type or None for a lone entry, where) from a --stats file."""
    if path.suffix == ".py":
        try:
            return read_stats(path, horizon, dim, state_dim), robot_type, f"{path}:data.params.train_datasets"
        except ReleaseFileError as e:
            raise StatsError(str(e)) from e
    try:
        text = path.read_text()
        doc = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, yaml.YAMLError) as e:
        raise StatsError(f"{path}: unreadable stats file ({e})") from e
    found = find_stats(doc)
    if found is None:
        raise StatsError(f"{path}: no stats found (mean/std of shape ({horizon}, {dim}) and "
                         f"q01/q99 of {state_dim}, per robot type or alone)")
    return _pick(found, path, robot_type, horizon, dim, state_dim, lone_type=robot_type)


def read_folder_stats(root: Path, files: tuple[str, ...], robot_type: str | None, horizon: int,
                      dim: int, state_dim: int) -> tuple[dict[str, np.ndarray], str | None, str] | None:
    """The stats of one robot type from the first processor file that has a table; None when
    no file has any."""
    for name in files:
        path = root / name
        if not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise StatsError(f"{path}: unreadable JSON ({e})") from e
        found = find_stats(doc)
        if found is not None:
            return _pick(found, path, robot_type, horizon, dim, state_dim, lone_type=robot_type)
    return None


def _pick(found, path: Path, robot_type: str | None, horizon: int, dim: int, state_dim: int,
          lone_type: str | None) -> tuple[dict[str, np.ndarray], str | None, str]:
    where, stats = found
    if _is_table(stats):
        src = f"{path}:{where}" if where else str(path)
        chosen = choose(stats, robot_type, src)
        key = f"{where}.{chosen}" if where else chosen
        return _checked(stats[chosen], f"{path}:{key}", horizon, dim, state_dim), chosen, f"{path.name}:{key}"
    return _checked(stats, f"{path}:{where or '(top)'}", horizon, dim, state_dim), lone_type, \
        f"{path.name}:{where or '(top)'}"
