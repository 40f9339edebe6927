"""Convert Xiaomi-Robotics-1 release weights into an xr1 checkpoint directory.

    python -m xr1_policy_node.model convert SRC --out DIR [--robot-type T] [--stats FILE]
        [--robot ROBOT_YAML] [--vlm-config CONFIG_JSON] [--tokenizer DIR] [--numerics release|xr1]

SRC is the hub's model folder as `hf download` leaves it (config.json + safetensors, read by
model/hub_folder.py, its stats per robot type by model/robot_stats.py), the hub's
`model_states.pt` (or the folder holding it), or a run directory of the official trainer
(`config.py` + `last.ckpt/checkpoint/mp_rank_00_model_states.pt`). No code from SRC is run.

Key families (release name after its `model.` prefix -> ours):
    vlm.model.*             -> model.*                 (Qwen3-VL, transformers' own names)
    vlm.lm_head.weight      -> lm_head.weight          (dropped when it equals the embedding)
    dit.layers.*            -> action_expert.layers.*
    sink / state_projector / action_projector / action_output_layer / t_embedder /
    t_projector             -> action_expert.<same>
    *_projector_choice.*    -> dropped: the release's Choice heads are training-only
Every other key is an error. Dimensions come from the tensors; what tensors cannot tell (vision
heads, rope, eps, special-token ids) comes from the Qwen3-VL config (`--vlm-config`, default:
the Qwen3-VL config inside a hub folder's config.json, else the xr1-5b preset, which is
Qwen3-VL-4B-Instruct's). The output's config.json records the source (kind, robot type, where
the stats came from, every file read and its sha256) for `model info`. Output goes to a temporary sibling of
--out that is renamed into place only when complete, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import hashlib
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

from .checkpoint_config import (
    CONFIG_FILE,
    FORMAT,
    FORMAT_VERSION,
    INDEX_FILE,
    NORM_FILE,
    SOURCE_KEY,
    TOKENIZER_FILE,
    WEIGHTS_FILE,
)
from .config import ChoiceConfig, ConfigError, DiTConfig, LayoutEntry, XR1Config
from .hub_folder import (
    FLOAT_DTYPES,
    HUB_CONFIG,
    PROCESSOR_FILES,
    TORCH_NAMES,
    HubFolder,
    HubFolderError,
    embedded_vlm_config,
    is_hub_folder,
)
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
from .robot_stats import StatsError, read_folder_stats, read_stats_file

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
FLOAT_TORCH_DTYPES = set(FLOAT_DTYPES.values())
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
    robot_type: str | None = None
    stats_from: str | None = None  # file:key the stats were read from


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


@dataclass
class Source:
    """The release's tensors by name (after the `model.` prefix), read one at a time."""

    path: Path  # the folder or file, for errors about the whole
    shapes: dict[str, tuple[int, ...]]
    dtypes: dict[str, str]  # torch's names: bfloat16, float32, int64, ...
    files: dict[str, Path]  # the file each tensor is in, for errors about one
    load: Callable[[str], torch.Tensor]
    equal: Callable[[str, str], bool]
    close: Callable[[], None] = lambda: None

    def order(self) -> list[str]:
        """Read order: file by file, so a sharded folder is streamed shard by shard."""
        return sorted(self.shapes, key=lambda k: (str(self.files[k]), k))


def _pt_source(weights: Path) -> Source:
    try:
        sd = read_state_dict(weights)
    except ReleaseFileError as e:
        raise ConvertError(str(e)) from e
    return Source(weights, {k: tuple(v.shape) for k, v in sd.items()},
                  {k: str(v.dtype).removeprefix("torch.") for k, v in sd.items()},
                  dict.fromkeys(sd, weights), sd.__getitem__, lambda a, b: torch.equal(sd[a], sd[b]))


def _hub_source(hub: HubFolder) -> Source:
    return Source(hub.root, {k: e.shape for k, e in hub.tensors.items()},
                  {k: TORCH_NAMES[e.dtype] for k, e in hub.tensors.items()},
                  {k: e.file for k, e in hub.tensors.items()}, hub.load, hub.equal, hub.close)


def _count(src: Source, prefix: str) -> int:
    pat = re.compile(re.escape(prefix) + r"(\d+)\.")
    return len({int(m.group(1)) for k in src.shapes if (m := pat.match(k))})


def _shape(src: Source, key: str) -> tuple[int, ...]:
    if key not in src.shapes:
        raise ConvertError(f"{src.path}: tensor {key} missing (needed to read the model's dimensions)")
    return src.shapes[key]


def infer_config(src: Source, base_vlm: dict[str, Any], layout: tuple[LayoutEntry, ...],
                 state_dim: int, numerics: str = "release") -> XR1Config:
    """An XR1Config whose every dimension is read off the tensors (`base_vlm`: the rest)."""
    lm, vis = "vlm.model.language_model.", "vlm.model.visual."
    vocab, hidden = _shape(src, lm + "embed_tokens.weight")
    q_out, _ = _shape(src, lm + "layers.0.self_attn.q_proj.weight")
    kv_out, _ = _shape(src, lm + "layers.0.self_attn.k_proj.weight")
    (head_dim,) = _shape(src, lm + "layers.0.self_attn.q_norm.weight")
    mlp, _ = _shape(src, lm + "layers.0.mlp.gate_proj.weight")
    v_hidden, _, temporal, patch, _ = _shape(src, vis + "patch_embed.proj.weight")
    v_mlp, _ = _shape(src, vis + "blocks.0.mlp.linear_fc1.weight")
    n_pos, _ = _shape(src, vis + "pos_embed.weight")
    v_out, _ = _shape(src, vis + "merger.linear_fc2.weight")
    (d,) = _shape(src, "sink.weight")[1:]
    (dit_hd,) = _shape(src, "dit.layers.0.attn.q_norm.weight")
    dit_mlp, _ = _shape(src, "dit.layers.0.mlp.gate_proj.weight")
    _, s_dim = _shape(src, "state_projector.layers.0.weight")
    _, a_dim = _shape(src, "action_projector.layers.0.weight")
    _, freq = _shape(src, "t_embedder.mlp.0.weight")
    n_text, n_vis, n_dit = _count(src, lm + "layers."), _count(src, vis + "blocks."), _count(src, "dit.layers.")
    n_deep = _count(src, vis + "deepstack_merger_list.")

    text = dict(base_vlm["text_config"], vocab_size=vocab, hidden_size=hidden, intermediate_size=mlp,
                num_hidden_layers=n_text, num_attention_heads=q_out // head_dim,
                num_key_value_heads=kv_out // head_dim, head_dim=head_dim)
    vision = dict(base_vlm["vision_config"], depth=n_vis, hidden_size=v_hidden, intermediate_size=v_mlp,
                  out_hidden_size=v_out, patch_size=patch, temporal_patch_size=temporal,
                  num_position_embeddings=n_pos)
    deep = list(vision.get("deepstack_visual_indexes", []))
    if len(deep) != n_deep or any(i >= n_vis for i in deep):
        raise ConvertError(f"{src.path}: {n_deep} deepstack mergers in the weights, but the Qwen3-VL "
                           f"config lists deepstack_visual_indexes {deep} for {n_vis} vision blocks "
                           "(pass the model's own config.json with --vlm-config)")
    if v_hidden % vision["num_heads"]:
        raise ConvertError(f"{src.path}: vision width {v_hidden} is not a multiple of num_heads "
                           f"{vision['num_heads']} (pass the model's config.json with --vlm-config)")
    head, emb = "vlm.lm_head.weight", lm + "embed_tokens.weight"
    tied = head not in src.shapes or src.equal(head, emb)
    dtype = {"bfloat16": "bfloat16", "float16": "float16"}.get(src.dtypes[emb], "float32")
    if a_dim != max(e.stop for e in layout):
        raise ConvertError(f"{src.path}: the weights act in {a_dim} dims, the robot layout covers "
                           f"{max(e.stop for e in layout)}")
    if s_dim != state_dim:
        raise ConvertError(f"{src.path}: the weights take a {s_dim}-dim state, the robot's state layout "
                           f"is {state_dim} wide")
    release = numerics == "release"
    try:
        return xr1_5b().replace(
            name="xr1-release", vlm={**base_vlm, "text_config": text, "vision_config": vision,
                                     "tie_word_embeddings": tied},
            dit=DiTConfig(hidden_size=d, intermediate_size=dit_mlp, num_attention_heads=d // dit_hd,
                          num_layers=n_dit, time_freq_dim=freq),
            choice=ChoiceConfig(num_candidates=0), action_dim=a_dim, state_dim=s_dim,
            action_layout=layout, dtype=dtype, state_norm="release", inference_head="flow",
            noise_scale=1.0, min_pixels=3136, max_pixels=160_000,
            flow_dtype="model" if release else "float32",
            action_norm="release" if release else "floored")
    except ConfigError as e:
        raise ConvertError(f"{src.path}: the weights' dimensions make no valid config: {e}") from e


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
    raise ConvertError(f"{src}: neither a Hugging Face model folder (config.json + model.safetensors "
                       f"or {INDEX_FILE}), nor a .pt file, nor a folder with {HUB_WEIGHTS}, nor a run "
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
    # the model's copy of the table: arm and joint are the robot description's business
    layout = tuple(LayoutEntry(e.name, e.start, e.stop, e.kind, masked=e.masked)
                   for e in desc.action_layout.entries)
    return layout, desc.state_layout.dim


def _vlm_base(vlm_config: Path | None, embedded: dict[str, Any] | None = None) -> dict[str, Any]:
    """Qwen3VLConfig kwargs: the given file's, else the Qwen3-VL config inside the hub folder's
    config.json, else Qwen3-VL-4B-Instruct's (the xr1-5b preset's)."""
    base = xr1_5b()
    if vlm_config is not None:
        try:
            raw = json.loads(vlm_config.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ConvertError(f"{vlm_config}: unreadable Qwen3-VL config.json ({e})") from e
        if embedded_vlm_config(raw) is not raw:
            raise ConvertError(f"{vlm_config}: not a Qwen3-VL config.json (needs text_config and vision_config)")
    elif embedded is not None:
        raw = embedded
    else:
        return base.vlm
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


def _sha256(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _provenance(kind: str, src: Path, files: list[Path], robot_type: str | None,
                stats_from: str | None, robot_yaml: Path) -> dict[str, Any]:
    """What the checkpoint came from, for `model info`: the source's files and their hashes."""
    root = src if src.is_dir() else src.parent
    named = {}
    for f in dict.fromkeys(files):
        try:
            name = str(f.resolve().relative_to(root.resolve()))
        except ValueError:
            name = str(f.resolve())
        named[name] = _sha256(f)
    repo = DEFAULT_ROBOT.parents[3]
    robot = robot_yaml.resolve()
    return {"kind": kind, "path": str(src.resolve()), "robot_type": robot_type,
            "stats": stats_from, "files": named,
            # the robot table the layout was taken from: the node must serve with the same
            "robot_description": str(robot.relative_to(repo)) if robot.is_relative_to(repo) else str(robot)}


def convert(src: Path | str, out: Path | str, robot: Path | str | None = None,
            vlm_config: Path | str | None = None, tokenizer: Path | str | None = None,
            max_shard_bytes: int = SHARD_BYTES,
            progress: Callable[[int, int], None] | None = None, robot_type: str | None = None,
            stats: Path | str | None = None, numerics: str = "release") -> Report:
    """A release checkpoint (hub folder, model_states.pt or run directory) -> an xr1 one.

    `robot_type` picks one robot's stats where the source holds several; `stats` reads them
    from a file instead; `numerics` "release" integrates the flow in the weights' dtype and
    divides by std + 1e-6, as the release serves, "xr1" keeps float32 and the floored std.
    """
    src, out = Path(src), Path(out)
    if numerics not in ("release", "xr1"):
        raise ConvertError(f"numerics {numerics!r} not in ['release', 'xr1']")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConvertError(f"{out}: exists and is not an empty directory")
    robot_yaml = Path(robot) if robot else DEFAULT_ROBOT
    layout, state_dim = _robot_layouts(robot_yaml)
    config_py, hub = None, None
    if is_hub_folder(src):
        try:
            hub = HubFolder.open(src)
        except HubFolderError as e:
            raise ConvertError(str(e)) from e
        source, weights = _hub_source(hub), src / HUB_CONFIG
        kind, embedded = "hub_folder", embedded_vlm_config(hub.config)
    else:
        weights, config_py = _sources(src)
        source, embedded = _pt_source(weights), None
        kind = "run_directory" if config_py is not None and src.is_dir() and (src / RUN_WEIGHTS).is_file() \
            else "model_states"
    try:
        tok_dir = _tokenizer_dir(Path(tokenizer) if tokenizer else None, weights, src)
        cfg = infer_config(source, _vlm_base(Path(vlm_config) if vlm_config else None, embedded),
                           layout, state_dim, numerics)
        found = _find_stats(src, hub, config_py, Path(stats) if stats else None, robot_type, cfg)
        files = ([source.path / HUB_CONFIG, *([src / INDEX_FILE] if (src / INDEX_FILE).is_file() else []),
                  *hub.weight_files, *(src / n for n in PROCESSOR_FILES if (src / n).is_file())]
                 if hub else [weights, *([config_py] if config_py else [])])
        files += [tok_dir / n for n in TOKENIZER_FILES if (tok_dir / n).is_file()]
        files += [Path(stats)] if stats else []
        chosen = found[1] if found else robot_type
        provenance = _provenance(kind, src, files, chosen, found[2] if found else None, robot_yaml)

        with torch.device("meta"):
            model = XR1Model(cfg)
        expected = {k: tuple(v.shape) for k, v in model.state_dict().items()}
        if cfg.vlm["tie_word_embeddings"]:
            expected.pop("lm_head.weight")

        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
        try:
            report = _write(source, expected, cfg, tmp, max_shard_bytes, progress)
            _write_side_files(tmp, cfg, found[0] if found else None, tok_dir, provenance)
            if out.exists():
                out.rmdir()
            tmp.rename(out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    except HubFolderError as e:
        raise ConvertError(str(e)) from e
    finally:
        source.close()
    report.out = out
    report.robot_type = chosen
    report.stats_from = provenance["stats"]
    return report


def _find_stats(src: Path, hub: HubFolder | None, config_py: Path | None, stats: Path | None,
                robot_type: str | None, cfg: XR1Config) -> tuple[dict[str, np.ndarray], str | None, str] | None:
    """(stats, robot type, where) from --stats, the hub folder's processor files or the run's
    config.py; None where the source has none (the hub's base model)."""
    dims = (cfg.chunk_size, cfg.action_dim, cfg.state_dim)
    try:
        if stats is not None:
            return read_stats_file(stats, robot_type, *dims)
        if hub is not None:
            found = read_folder_stats(src, PROCESSOR_FILES, robot_type, *dims)
            if found is None and robot_type is not None:
                raise ConvertError(f"{src}: --robot-type {robot_type} given, but none of "
                                   f"{', '.join(PROCESSOR_FILES)} holds normalisation stats "
                                   "(pass them with --stats FILE)")
            return found
        if config_py is not None:
            return read_stats(config_py, *dims), robot_type, f"{config_py.name}:data.params.train_datasets"
    except (StatsError, ReleaseFileError) as e:
        raise ConvertError(str(e)) from e
    return None


def _write(src: Source, expected: dict[str, tuple[int, ...]], cfg: XR1Config, tmp: Path,
           max_shard_bytes: int, progress: Callable[[int, int], None] | None) -> Report:
    """Map and check every tensor first (names, shapes, dtypes: nothing read), then copy them,
    one source tensor read and one output shard in memory at a time."""
    report = Report(out=tmp, config=cfg)
    plan: list[tuple[str, str]] = []
    for key in src.order():
        where = src.files[key]
        try:
            ours = map_key(key)
        except KeyError:
            raise ConvertError(f"{where}: unmapped tensor {key} (not a part of the release's "
                               "XR-1 that xr1 knows)") from None
        fam = _family(key)
        if ours is None or (ours == "lm_head.weight" and ours not in expected):
            why = "training-only Choice head" if ours is None else "tied: the token embedding"
            report.dropped.setdefault(fam, {"tensors": 0, "why": why})["tensors"] += 1
            continue
        if ours not in expected:
            raise ConvertError(f"{where}: tensor {key} maps to {ours}, which the model built from "
                               "the tensors' dimensions does not have")
        if src.shapes[key] != expected[ours]:
            raise ConvertError(f"{where}: tensor {key} has shape {src.shapes[key]}, "
                               f"{ours} needs {expected[ours]}")
        if src.dtypes[key] not in FLOAT_TORCH_DTYPES:
            raise ConvertError(f"{where}: tensor {key} has dtype {src.dtypes[key]}, expected floating point "
                               "(float32, bfloat16, float16 or float64)")
        report.mapped[fam] = report.mapped.get(fam, 0) + 1
        plan.append((key, ours))
    missing = sorted(set(expected) - {o for _, o in plan})
    if missing:
        raise ConvertError(f"{src.path}: {len(missing)} tensors the model needs are absent: "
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
        t = src.load(key)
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
                      tok_dir: Path, provenance: dict[str, Any]) -> None:
    (tmp / CONFIG_FILE).write_text(json.dumps(
        {"format": FORMAT, "format_version": FORMAT_VERSION, "config": cfg.to_dict(),
         SOURCE_KEY: provenance},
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
            "norm_stats": (report.out / NORM_FILE).is_file(), "robot_type": report.robot_type,
            "stats_from": report.stats_from,
            "dims": {"vlm_layers": report.config.num_layers, "dit_layers": report.config.dit_layers,
                     "dit_hidden": report.config.dit.hidden_size, "state": report.config.state_dim,
                     "action": report.config.action_dim}}
