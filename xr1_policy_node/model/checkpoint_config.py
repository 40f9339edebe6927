"""A checkpoint's config.json, read without torch: the file names, the format and its check.

The worker reads it before it imports torch, so that a wrong checkpoint path or a bad config
is reported in a second rather than after the ten that torch takes to import here.
model/checkpoint.py (weights, norm stats, tokenizer) and model/convert.py build on it.
"""

from __future__ import annotations

import json
from pathlib import Path

from .config import ConfigError, XR1Config

FORMAT = "xr1-policy"
FORMAT_VERSION = 2  # 2: the release's DiT
RETIRED_VERSIONS = {1: "xr1's earlier DiT, no longer served: retrain (make train-small) or convert"}
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
INDEX_FILE = "model.safetensors.index.json"
NORM_FILE = "norm_stats.safetensors"
TOKENIZER_FILE = "tokenizer.json"
SOURCE_KEY = "source"  # config.json: what a converted checkpoint came from (model/convert.py)
DEFAULT_SHARD_BYTES = 2 * 1024**3


class CheckpointError(ValueError):
    """A checkpoint file is missing, unreadable or does not match its config."""


def load_config(ckpt: Path | str) -> XR1Config:
    path = Path(ckpt) / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(f"{path}: missing")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an {FORMAT} config (missing format: {FORMAT!r})")
    version = doc.get("format_version")
    if version in RETIRED_VERSIONS:
        raise CheckpointError(f"{path}: format_version {version} ({RETIRED_VERSIONS[version]})")
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{path}: format_version {version!r}, expected {FORMAT_VERSION}")
    dit = doc["config"].get("dit") if isinstance(doc.get("config"), dict) else None
    if isinstance(dit, dict) and dit.get("cond_dim") == 0:
        del dit["cond_dim"]  # format 2 written while the earlier DiT existed: 0 meant the release's
    try:
        cfg = XR1Config.from_dict(doc.get("config"), source=f"{path}: config")
    except ConfigError as e:
        raise CheckpointError(str(e)) from e
    return cfg
