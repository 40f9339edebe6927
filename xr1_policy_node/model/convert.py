"""Convert Xiaomi-Robotics-1 release weights into an xr1 checkpoint directory.

    python -m xr1_policy_node.model convert SRC --out DIR [--robot ROBOT_YAML]
        [--vlm-config CONFIG_JSON] [--tokenizer DIR_OR_FILE]

SRC is the hub's `model_states.pt` (or the folder holding it), or a run directory of the
official trainer (`config.py` + `last.ckpt/checkpoint/mp_rank_00_model_states.pt`).

Key families (release name after its `model.` prefix -> ours):
    vlm.model.*             -> model.*                 (Qwen3-VL, transformers' own names)
    vlm.lm_head.weight      -> lm_head.weight          (dropped when it equals the embedding)
    dit.layers.*            -> action_expert.layers.*
    sink / state_projector / action_projector / action_output_layer / t_embedder /
    t_projector             -> action_expert.<same>
    *_projector_choice.*    -> dropped: the release's Choice heads are training-only
Every other key is an error. Dimensions come from the tensors; what tensors cannot tell (vision
heads, rope, eps, special-token ids) comes from the Qwen3-VL config (`--vlm-config`, default:
the xr1-5b preset, which is Qwen3-VL-4B-Instruct's). Output goes to a temporary sibling of
--out that is renamed into place only when complete, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import save_file

from .checkpoint import (
    CONFIG_FILE,
    FORMAT,
    FORMAT_VERSION,
    INDEX_FILE,
    NORM_FILE,
    TOKENIZER_FILE,
    WEIGHTS_FILE,
)
from .config import ChoiceConfig, ConfigError, DiTConfig, LayoutEntry, XR1Config
from .modeling import XR1Model
from .presets import xr1_5b
from .release_files import (
    HUB_WEIGHTS,
    RUN_CONFIG,
    RUN_WEIGHTS,
    ReleaseFileError,
    read_state_dict,
    read_stats,
)

DEFAULT_ROBOT = Path(__file__).resolve().parents[2] / "config/robots/xr1_bimanual/release_layout.yaml"
SHARD_BYTES = 1024**3  # one shard is held in memory while it is written
TOKENIZER_FILES = (TOKENIZER_FILE, "tokenizer_config.json", "special_tokens_map.json",
                   "preprocessor_config.json", "chat_template.json", "chat_template.jinja")
# release prefix -> our prefix; the order matters only for readability
KEY_MAP: tuple[tuple[str, str], ...] = (
    ("vlm.model.", "model."),
    ("vlm.lm_head.", "lm_head."),
    ("dit.layers.", "action_expert.layers."),
    *((f"{n}.", f"action_expert.{n}.") for n in ("sink", "state_projector", "action_projector",
                                                 "action_output_layer", "t_embedder", "t_projector")),
)
DROPPED = ("state_projector_choice.", "action_projector_choice.", "score_projector_choice.")


class ConvertError(ValueError):
    """The source cannot be converted; the message names the file and what is wrong."""


@dataclass
class Report:
    out: Path
    config: XR1Config
    mapped: dict[str, int] = field(default_factory=dict)  # key family -> tensors
    dropped: dict[str, dict[str, Any]] = field(default_factory=dict)  # family -> tensors, why
    tensors: int = 0
    bytes: int = 0


def _family(key: str) -> str:
    """vlm.model.language_model, vlm.model.visual, vlm.lm_head, dit.layers, sink, ..."""
    n = 3 if key.startswith("vlm.model.") else 2 if key.startswith(("vlm.", "dit.")) else 1
    return ".".join(key.split(".")[:n])


def map_key(key: str) -> str | None:
    """Our name for a release key; None for a known training-only key; KeyError otherwise."""
    if key.startswith(DROPPED):
        return None
    for src, dst in KEY_MAP:
        if key.startswith(src):
            return dst + key[len(src):]
    raise KeyError(key)


def _count(sd: dict[str, torch.Tensor], prefix: str) -> int:
    pat = re.compile(re.escape(prefix) + r"(\d+)\.")
    return len({int(m.group(1)) for k in sd if (m := pat.match(k))})


def _shape(sd: dict[str, torch.Tensor], key: str, src: Path) -> tuple[int, ...]:
    if key not in sd:
        raise ConvertError(f"{src}: tensor {key} missing (needed to read the model's dimensions)")
    return tuple(sd[key].shape)


def infer_config(sd: dict[str, torch.Tensor], src: Path, base_vlm: dict[str, Any],
                 layout: tuple[LayoutEntry, ...], state_dim: int) -> XR1Config:
    """An XR1Config whose every dimension is read off the tensors (`base_vlm`: the rest)."""
    lm, vis = "vlm.model.language_model.", "vlm.model.visual."
    vocab, hidden = _shape(sd, lm + "embed_tokens.weight", src)
    q_out, _ = _shape(sd, lm + "layers.0.self_attn.q_proj.weight", src)
    kv_out, _ = _shape(sd, lm + "layers.0.self_attn.k_proj.weight", src)
    (head_dim,) = _shape(sd, lm + "layers.0.self_attn.q_norm.weight", src)
    mlp, _ = _shape(sd, lm + "layers.0.mlp.gate_proj.weight", src)
    v_hidden, _, temporal, patch, _ = _shape(sd, vis + "patch_embed.proj.weight", src)
    v_mlp, _ = _shape(sd, vis + "blocks.0.mlp.linear_fc1.weight", src)
    n_pos, _ = _shape(sd, vis + "pos_embed.weight", src)
    v_out, _ = _shape(sd, vis + "merger.linear_fc2.weight", src)
    (d,) = _shape(sd, "sink.weight", src)[1:]
    (dit_hd,) = _shape(sd, "dit.layers.0.attn.q_norm.weight", src)
    dit_mlp, _ = _shape(sd, "dit.layers.0.mlp.gate_proj.weight", src)
    _, s_dim = _shape(sd, "state_projector.layers.0.weight", src)
    _, a_dim = _shape(sd, "action_projector.layers.0.weight", src)
    _, freq = _shape(sd, "t_embedder.mlp.0.weight", src)
    n_text, n_vis, n_dit = _count(sd, lm + "layers."), _count(sd, vis + "blocks."), _count(sd, "dit.layers.")
    n_deep = _count(sd, vis + "deepstack_merger_list.")

    text = dict(base_vlm["text_config"], vocab_size=vocab, hidden_size=hidden, intermediate_size=mlp,
                num_hidden_layers=n_text, num_attention_heads=q_out // head_dim,
                num_key_value_heads=kv_out // head_dim, head_dim=head_dim)
    vision = dict(base_vlm["vision_config"], depth=n_vis, hidden_size=v_hidden, intermediate_size=v_mlp,
                  out_hidden_size=v_out, patch_size=patch, temporal_patch_size=temporal,
                  num_position_embeddings=n_pos)
    deep = list(vision.get("deepstack_visual_indexes", []))
    if len(deep) != n_deep or any(i >= n_vis for i in deep):
        raise ConvertError(f"{src}: {n_deep} deepstack mergers in the weights, but the Qwen3-VL "
                           f"config lists deepstack_visual_indexes {deep} for {n_vis} vision blocks "
                           "(pass the model's own config.json with --vlm-config)")
    if v_hidden % vision["num_heads"]:
        raise ConvertError(f"{src}: vision width {v_hidden} is not a multiple of num_heads "
                           f"{vision['num_heads']} (pass the model's config.json with --vlm-config)")
    lm_head = sd.get("vlm.lm_head.weight")
    emb = sd[lm + "embed_tokens.weight"]
    tied = lm_head is None or (lm_head.shape == emb.shape and torch.equal(lm_head, emb))
    dtype = {torch.bfloat16: "bfloat16", torch.float16: "float16"}.get(emb.dtype, "float32")
    if a_dim != max(e.stop for e in layout):
        raise ConvertError(f"{src}: the weights act in {a_dim} dims, the robot layout covers "
                           f"{max(e.stop for e in layout)}")
    if s_dim != state_dim:
        raise ConvertError(f"{src}: the weights take a {s_dim}-dim state, the robot's state layout "
                           f"is {state_dim} wide")
    try:
        return xr1_5b().replace(
            name="xr1-release", vlm={**base_vlm, "text_config": text, "vision_config": vision,
                                     "tie_word_embeddings": tied},
            dit=DiTConfig(hidden_size=d, intermediate_size=dit_mlp, num_attention_heads=d // dit_hd,
                          num_layers=n_dit, time_freq_dim=freq),
            choice=ChoiceConfig(num_candidates=0), action_dim=a_dim, state_dim=s_dim,
            action_layout=layout, dtype=dtype, state_norm="release", inference_head="flow",
            noise_scale=1.0, min_pixels=3136, max_pixels=160_000)
    except ConfigError as e:
        raise ConvertError(f"{src}: the weights' dimensions make no valid config: {e}") from e


def _sources(src: Path) -> tuple[Path, Path | None]:
    """(weights .pt, config.py or None)."""
    if src.is_file():
        return src, None
    if (src / RUN_WEIGHTS).is_file():
        if not (src / RUN_CONFIG).is_file():
            raise ConvertError(f"{src / RUN_CONFIG}: missing (a run directory carries its config.py "
                               "with the action statistics)")
        return src / RUN_WEIGHTS, src / RUN_CONFIG
    if (src / HUB_WEIGHTS).is_file():
        return src / HUB_WEIGHTS, (src / RUN_CONFIG) if (src / RUN_CONFIG).is_file() else None
    raise ConvertError(f"{src}: neither a .pt file, nor a folder with {HUB_WEIGHTS}, nor a run "
                       f"directory with {RUN_WEIGHTS}")


def _tokenizer_dir(given: Path | None, weights: Path, src: Path) -> Path:
    for d in ([given] if given else []) + [weights.parent, src]:
        d = d.parent if d.is_file() else d
        if (d / TOKENIZER_FILE).is_file():
            return d
    if given:
        raise ConvertError(f"{given}: no {TOKENIZER_FILE} there")
    raise ConvertError(f"{weights}: no {TOKENIZER_FILE} beside it; pass --tokenizer with the Qwen3-VL "
                       f"folder it was trained from (e.g. Qwen/Qwen3-VL-4B-Instruct, which has {TOKENIZER_FILE})")


def _robot_layouts(robot_yaml: Path) -> tuple[tuple[LayoutEntry, ...], int]:
    from xr1_policy_node.kinematics.description import DescriptionError, RobotDescription

    try:
        desc = RobotDescription.load(robot_yaml)
    except DescriptionError as e:
        raise ConvertError(str(e)) from e
    layout = tuple(LayoutEntry(e.name, e.start, e.stop, e.kind, e.masked)
                   for e in desc.action_layout.entries)
    return layout, desc.state_layout.dim


def _vlm_base(vlm_config: Path | None) -> dict[str, Any]:
    """Qwen3VLConfig kwargs: Qwen3-VL-4B-Instruct's (the xr1-5b preset's), or the given file's."""
    base = xr1_5b()
    if vlm_config is None:
        return base.vlm
    try:
        raw = json.loads(vlm_config.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConvertError(f"{vlm_config}: unreadable Qwen3-VL config.json ({e})") from e
    if not isinstance(raw, dict) or not isinstance(raw.get("text_config"), dict) \
            or not isinstance(raw.get("vision_config"), dict):
        raise ConvertError(f"{vlm_config}: not a Qwen3-VL config.json (needs text_config and vision_config)")
    keep = ("image_token_id", "video_token_id", "vision_start_token_id", "vision_end_token_id")
    text = {k: v for k, v in raw["text_config"].items() if k in base.vlm["text_config"] or k == "rope_parameters"}
    if "rope_scaling" in raw["text_config"] and "rope_parameters" not in text:  # transformers 4.x name
        rs = dict(raw["text_config"]["rope_scaling"])
        rs.setdefault("rope_theta", raw["text_config"].get("rope_theta", 5_000_000.0))
        text["rope_parameters"] = rs
    vision = {k: v for k, v in raw["vision_config"].items() if k in base.vlm["vision_config"]}
    return {**base.vlm, **{k: raw[k] for k in keep if k in raw},
            "text_config": {**base.vlm["text_config"], **text},
            "vision_config": {**base.vlm["vision_config"], **vision}}


def convert(src: Path | str, out: Path | str, robot: Path | str | None = None,
            vlm_config: Path | str | None = None, tokenizer: Path | str | None = None,
            max_shard_bytes: int = SHARD_BYTES,
            progress: Callable[[int, int], None] | None = None) -> Report:
    src, out = Path(src), Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConvertError(f"{out}: exists and is not an empty directory")
    weights, config_py = _sources(src)
    layout, state_dim = _robot_layouts(Path(robot) if robot else DEFAULT_ROBOT)
    tok_dir = _tokenizer_dir(Path(tokenizer) if tokenizer else None, weights, src)
    try:
        sd = read_state_dict(weights)
    except ReleaseFileError as e:
        raise ConvertError(str(e)) from e
    cfg = infer_config(sd, weights, _vlm_base(Path(vlm_config) if vlm_config else None), layout, state_dim)
    stats = None
    if config_py is not None:
        try:
            stats = read_stats(config_py, cfg.chunk_size, cfg.action_dim, cfg.state_dim)
        except ReleaseFileError as e:
            raise ConvertError(str(e)) from e

    with torch.device("meta"):
        model = XR1Model(cfg)
    expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    if cfg.vlm["tie_word_embeddings"]:
        expected.pop("lm_head.weight")

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        report = _write(sd, weights, expected, cfg, tmp, max_shard_bytes, progress)
        _write_side_files(tmp, cfg, stats, tok_dir)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    report.out = out
    return report


def _write(sd: dict[str, torch.Tensor], weights: Path, expected: dict[str, tuple[int, ...]],
           cfg: XR1Config, tmp: Path, max_shard_bytes: int,
           progress: Callable[[int, int], None] | None) -> Report:
    """Map, check and shard the tensors, one shard in memory at a time."""
    report = Report(out=tmp, config=cfg)
    plan: list[tuple[str, str]] = []
    for key in sorted(sd):
        try:
            ours = map_key(key)
        except KeyError:
            raise ConvertError(f"{weights}: unmapped tensor {key} (not a part of the release's "
                               "XR-1 that xr1 knows)") from None
        fam = _family(key)
        if ours is None or (ours == "lm_head.weight" and ours not in expected):
            why = "training-only Choice head" if ours is None else "tied: the token embedding"
            report.dropped.setdefault(fam, {"tensors": 0, "why": why})["tensors"] += 1
            continue
        if ours not in expected:
            raise ConvertError(f"{weights}: tensor {key} maps to {ours}, which the model built from "
                               "the tensors' dimensions does not have")
        if tuple(sd[key].shape) != expected[ours]:
            raise ConvertError(f"{weights}: tensor {key} has shape {tuple(sd[key].shape)}, "
                               f"{ours} needs {expected[ours]}")
        if not sd[key].is_floating_point():
            raise ConvertError(f"{weights}: tensor {key} has dtype {sd[key].dtype}, expected floating point")
        report.mapped[fam] = report.mapped.get(fam, 0) + 1
        plan.append((key, ours))
    missing = sorted(set(expected) - {o for _, o in plan})
    if missing:
        raise ConvertError(f"{weights}: {len(missing)} tensors the model needs are absent: "
                           f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}")

    shard: dict[str, torch.Tensor] = {}
    size, names, weight_map = 0, [], {}

    def flush() -> None:
        nonlocal shard, size
        name = f"model-{len(names) + 1:05d}.safetensors"
        save_file(shard, str(tmp / name), metadata={"format": "pt"})
        names.append(name)
        weight_map.update({k: name for k in shard})
        shard, size = {}, 0

    for i, (key, ours) in enumerate(plan):
        t = sd[key]
        nbytes = t.numel() * t.element_size()
        if shard and size + nbytes > max_shard_bytes:
            flush()
        shard[ours] = t.contiguous()  # a view of the mmap'd file: read once, when written
        size += nbytes
        report.tensors += 1
        report.bytes += nbytes
        if progress:
            progress(i + 1, len(plan))
    if shard:
        flush()
    if len(names) == 1:
        (tmp / names[0]).rename(tmp / WEIGHTS_FILE)
    else:
        final = {}
        for i, name in enumerate(names):
            new = f"model-{i + 1:05d}-of-{len(names):05d}.safetensors"
            (tmp / name).rename(tmp / new)
            final[name] = new
        (tmp / INDEX_FILE).write_text(json.dumps(
            {"metadata": {"total_size": report.bytes},
             "weight_map": {k: final[v] for k, v in sorted(weight_map.items())}}, indent=2) + "\n")
    return report


def _write_side_files(tmp: Path, cfg: XR1Config, stats: dict[str, np.ndarray] | None,
                      tok_dir: Path) -> None:
    (tmp / CONFIG_FILE).write_text(json.dumps(
        {"format": FORMAT, "format_version": FORMAT_VERSION, "config": cfg.to_dict()},
        indent=2, sort_keys=True) + "\n")
    if stats is not None:
        save_file({"state_q01": torch.from_numpy(stats["q01"][0].astype(np.float32)),
                   "state_q99": torch.from_numpy(stats["q99"][0].astype(np.float32)),
                   "action_mean": torch.from_numpy(stats["mean"].astype(np.float32)),
                   "action_std": torch.from_numpy(stats["std"].astype(np.float32))},
                  str(tmp / NORM_FILE))
    for name in TOKENIZER_FILES:
        if (tok_dir / name).is_file():
            shutil.copy2(tok_dir / name, tmp / name)


def summary(report: Report) -> dict[str, Any]:
    return {"checkpoint": str(report.out), "tensors": report.tensors, "bytes": report.bytes,
            "mapped": report.mapped, "dropped": report.dropped,
            "norm_stats": (report.out / NORM_FILE).is_file(),
            "dims": {"vlm_layers": report.config.num_layers, "dit_layers": report.config.dit_layers,
                     "dit_hidden": report.config.dit.hidden_size, "state": report.config.state_dim,
                     "action": report.config.action_dim}}
