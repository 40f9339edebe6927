"""Typed, validated configuration of the XR-1 policy (VLM + DiT + Choice Policy head).

Every field says what it means; a bad value fails at construction with the field's name.
`to_dict` / `from_dict` go through `dataclasses` so they cannot drift from the fields.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from xr1_msgs_py.topics import CAMERA_TABLE
from xr1_policy_node.kinematics.layout import ACTION_KINDS as ACTION_KINDS  # re-exported
from xr1_policy_node.kinematics.layout import LayoutEntry, LayoutError  # the codec's, one type

CAMERAS: tuple[str, ...] = tuple(c.key for c in CAMERA_TABLE)  # the robot's views, prompt order
INFERENCE_HEADS: frozenset[str] = frozenset({"flow", "choice"})
DTYPES: frozenset[str] = frozenset({"float32", "bfloat16", "float16"})
FLOW_PREDICTIONS: frozenset[str] = frozenset({"velocity", "sample"})
PREFIX_SOURCES: frozenset[str] = frozenset({"label", "executed"})


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range (a bad layout entry built
    directly raises the kinematics' LayoutError; from_dict reports it as a ConfigError)."""


# Action layout v1 of our robot (D = 19), the same table as config/robots/xr1_bimanual/robot.yaml.
DEFAULT_ACTION_LAYOUT: tuple[LayoutEntry, ...] = (
    LayoutEntry("left_ee_pos", 0, 3, "ee_delta_pos"),
    LayoutEntry("left_ee_rot", 3, 6, "ee_delta_rot"),
    LayoutEntry("left_gripper", 6, 7, "gripper_abs"),
    LayoutEntry("right_ee_pos", 7, 10, "ee_delta_pos"),
    LayoutEntry("right_ee_rot", 10, 13, "ee_delta_rot"),
    LayoutEntry("right_gripper", 13, 14, "gripper_abs"),
    LayoutEntry("base_twist", 14, 17, "base_vel"),
    LayoutEntry("waist_yaw", 17, 18, "joint_delta"),
    LayoutEntry("torso_lift", 18, 19, "joint_delta"),
)


@dataclass(frozen=True)
class DiTConfig:
    """The action expert (the release's DiT). head_dim and the cache's KV heads are the VLM's."""

    hidden_size: int  # DiT width d = num_attention_heads x the VLM's head_dim
    intermediate_size: int  # SwiGLU width (the release: 4 d)
    num_attention_heads: int  # query heads (the release: d / 128)
    num_layers: int = 0  # 0: as many as the VLM; fewer pair with the VLM's last layers
    time_freq_dim: int = 256  # sinusoidal features of tau

    def __post_init__(self) -> None:
        for name in ("hidden_size", "intermediate_size", "num_attention_heads", "time_freq_dim"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"dit.{name} must be > 0, got {getattr(self, name)}")
        if self.num_layers < 0:
            raise ConfigError(f"dit.num_layers must be >= 0, got {self.num_layers}")
        if self.hidden_size % self.num_attention_heads:
            raise ConfigError(f"dit.hidden_size {self.hidden_size} is not a multiple of "
                              f"num_attention_heads {self.num_attention_heads}")
        if self.time_freq_dim % 2:
            raise ConfigError(f"dit.time_freq_dim must be even, got {self.time_freq_dim}")


@dataclass(frozen=True)
class ChoiceConfig:
    """Choice Policy head on the VLM: K candidate chunks and K scores."""

    num_candidates: int = 5  # K; 0: no Choice head (converted release weights: theirs is
    # training-only and is dropped by the converter)
    state_mlp_hidden: int = 0  # hidden width of the state MLP; 0 -> the VLM hidden size

    def __post_init__(self) -> None:
        if self.num_candidates < 0:
            raise ConfigError(f"choice.num_candidates must be >= 0, got {self.num_candidates}")
        if self.state_mlp_hidden < 0:
            raise ConfigError(f"choice.state_mlp_hidden must be >= 0, got {self.state_mlp_hidden}")


@dataclass(frozen=True)
class XR1Config:
    """Whole-policy configuration. `vlm` holds `transformers.Qwen3VLConfig` keyword arguments."""

    name: str  # preset name, informational
    vlm: dict[str, Any]  # Qwen3VLConfig(**vlm): text_config, vision_config, token ids, tying
    dit: DiTConfig
    choice: ChoiceConfig = field(default_factory=ChoiceConfig)
    chunk_size: int = 30  # H, actions per chunk
    action_dim: int = 19  # D, must equal the layout's extent
    state_dim: int = 32  # S, length of the policy's state input
    action_layout: tuple[LayoutEntry, ...] = DEFAULT_ACTION_LAYOUT
    cameras: tuple[str, ...] = CAMERAS  # views fed to the VLM, in prompt order
    min_pixels: int = 32 * 32  # image sizing: each view resized to a multiple of 32 within
    max_pixels: int = 160_000  # [min_pixels, max_pixels] (XR-1 default 160,000)
    max_image_side: int = 4096  # larger input images are rejected, not resized
    max_instruction_tokens: int = 128
    prompt_length: int = 0  # left-pad every prompt to this many tokens (0: as long as it is)
    num_steps: int = 5  # Euler steps at inference
    step_dt: float = 0.2  # Euler step size; num_steps * step_dt must be <= 1
    inference_head: str = "flow"  # "flow" (DiT) or "choice" (lowest-score candidate, one pass)
    # std of the initial noise at inference; 0 integrates from the prior's mean, which gives
    # one deterministic chunk per observation (a small model's samples scatter by centimetres)
    noise_scale: float = 1.0
    max_prefix: int = 6  # longest committed-action prefix (trained 1..max_prefix)
    # actions per second of the chunks it was trained on (the data's rate: the sim records at
    # the node's chunk_rate_hz); 0 = unknown (checkpoints made before it was recorded, and the
    # converted release ones); the node warns when its chunk_rate_hz differs from a known rate
    action_rate_hz: float = 0.0
    position_gap: int = 10  # extra M-RoPE positions between the clean prefix and the rest
    prefix_hide_prob: float = 0.5  # training: each prefix action but the last 2 is hidden
    # from the later tokens with this probability (the release's prefix dropout)
    prefix_prob: float = 0.5  # probability a training sample gets a clean prefix
    # training: std (normalised units) of a random offset added to a clean prefix, the same at
    # each of its steps: served, the prefix is the model's own earlier output, not the
    # expert's, and the model should go back to the plan from one that strays (0: off)
    prefix_noise_std: float = 0.0
    # training: what a clean prefix shows. "label": the label chunk's own first actions (the
    # release); "executed": the chunk the robot was executing at the sample's frame, where the
    # data has it (TrainBatch.committed), as the node serves it: it leads the measured state
    # by the tracking lag, the label's first action does not (data/committed.py)
    prefix_source: str = "label"
    # training, with an executed prefix: the target after it eases linearly from the prefix's
    # last action onto the label over this many steps, so the chunk goes on from what is
    # committed and is back on the expert's plan from the measured state after them (0: the
    # label as it is)
    prefix_ease_steps: int = 0
    flow_samples_per_vlm_pass: int = 4  # timesteps per sample sharing one VLM pass
    tau_beta_alpha: float = 1.5  # u ~ Beta(alpha, 1), tau = (1 - u) * tau_scale
    tau_scale: float = 0.999
    # training: probability that a flow sample's tau is one of the sampler's own Euler points
    # (0, step_dt, ..., (num_steps - 1) * step_dt) instead of a Beta draw: served, the field is
    # only ever queried there, and a field that passes noise through there leaks it into the
    # chunk (noise_scale 1); 0: off
    tau_grid_prob: float = 0.0
    # what the DiT's output means: "velocity" (the release: a - eps) or "sample" (the clean chunk
    # a; the sampler turns it into the straight path's velocity (a_hat - x) / (1 - tau) and the
    # flow loss compares chunks). A velocity field must cancel its input's noise to the last
    # digit; a sample needs none of it, so noise 1 then draws next to the same chunk
    flow_prediction: str = "velocity"
    ntp_weight: float = 0.1  # lambda of L_NTP
    # training: weight of the next-token loss on questions about the sample's own views
    # (TrainBatch.questions, data/view_questions.py), a second VLM pass; 0: off
    view_qa_weight: float = 0.0
    # training: the share of those questions that ask where a view shows a cube (the cell of a
    # 8 x 8 split), not which cubes a wrist view shows; 0: none
    view_qa_where: float = 0.0
    # training: the share of those questions that ask, after the task line and instruction,
    # where a view shows the cube the instruction names (data/view_questions.py); 0: none
    view_qa_target: float = 0.0
    # "paper": L_flow + L_regression + ntp_weight L_NTP (eq. 1); "release": the released
    # trainer's 0.5 weighted MSE + fft_weight FFT loss + 0.5 WTA + 0.5 score (model/train.py)
    loss: str = "paper"
    fft_weight: float = 1.0  # c of the release's FFT-over-time term (its freq_coefficient)
    dtype: str = "float32"  # weights and compute dtype
    # "quantile": 1st/99th percentiles to [-1, 1], unclipped (ours); "release": the same,
    # clipped, and 0 where q99 <= q01 (Xiaomi-Robotics-1; the converter sets it)
    state_norm: str = "quantile"
    # actions: "floored": (a - mean) / max(std, 1e-6), 0 where std <= 1e-6 (ours); "release":
    # (a - mean) / (std + 1e-6), as the release normalises the committed prefix
    action_norm: str = "floored"
    # the dtype the Euler steps accumulate in: "float32" (ours), or "model": the weights' own,
    # as the release integrates (bf16 for its checkpoints)
    flow_dtype: str = "float32"

    def __post_init__(self) -> None:
        for name in ("chunk_size", "action_dim", "state_dim", "num_steps", "max_instruction_tokens",
                     "min_pixels", "max_pixels", "max_image_side", "flow_samples_per_vlm_pass"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.min_pixels > self.max_pixels:
            raise ConfigError(f"min_pixels {self.min_pixels} > max_pixels {self.max_pixels}")
        if not (self.step_dt > 0 and self.num_steps * self.step_dt <= 1 + 1e-6):
            raise ConfigError(
                f"step_dt {self.step_dt} with num_steps {self.num_steps} must integrate within tau<=1"
            )
        if self.inference_head not in INFERENCE_HEADS:
            raise ConfigError(f"inference_head {self.inference_head!r} not in {sorted(INFERENCE_HEADS)}")
        if not (math.isfinite(self.action_rate_hz) and self.action_rate_hz >= 0):
            raise ConfigError(f"action_rate_hz must be >= 0 (0: unknown), got {self.action_rate_hz}")
        if self.prompt_length < 0:
            raise ConfigError(f"prompt_length must be >= 0, got {self.prompt_length}")
        if self.loss not in ("paper", "release"):
            raise ConfigError(f"loss {self.loss!r} not in ['paper', 'release']")
        for name in ("fft_weight", "view_qa_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {v}")
        for name in ("view_qa_where", "view_qa_target"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.state_norm not in ("quantile", "release"):
            raise ConfigError(f"state_norm {self.state_norm!r} not in ['quantile', 'release']")
        if self.action_norm not in ("floored", "release"):
            raise ConfigError(f"action_norm {self.action_norm!r} not in ['floored', 'release']")
        if self.flow_dtype not in ("float32", "model"):
            raise ConfigError(f"flow_dtype {self.flow_dtype!r} not in ['float32', 'model']")
        if self.dtype not in DTYPES:
            raise ConfigError(f"dtype {self.dtype!r} not in {sorted(DTYPES)}")
        if not (0 <= self.max_prefix < self.chunk_size):
            raise ConfigError(f"max_prefix must be in [0, chunk_size), got {self.max_prefix}")
        if not (math.isfinite(self.noise_scale) and self.noise_scale >= 0):
            raise ConfigError(f"noise_scale must be finite and >= 0, got {self.noise_scale}")
        for name in ("prefix_prob", "prefix_hide_prob"):
            if not (0.0 <= getattr(self, name) <= 1.0):
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.position_gap < 0:
            raise ConfigError(f"position_gap must be >= 0, got {self.position_gap}")
        if not (math.isfinite(self.prefix_noise_std) and self.prefix_noise_std >= 0):
            raise ConfigError(f"prefix_noise_std must be finite and >= 0, got {self.prefix_noise_std}")
        if self.prefix_source not in PREFIX_SOURCES:
            raise ConfigError(f"prefix_source {self.prefix_source!r} not in {sorted(PREFIX_SOURCES)}")
        if not (0 <= self.prefix_ease_steps <= self.chunk_size):
            raise ConfigError(f"prefix_ease_steps must be in [0, chunk_size], got {self.prefix_ease_steps}")
        if self.inference_head == "choice" and self.choice.num_candidates == 0:
            raise ConfigError("inference_head 'choice' needs choice.num_candidates >= 1")
        if self.flow_prediction not in FLOW_PREDICTIONS:
            raise ConfigError(f"flow_prediction {self.flow_prediction!r} not in {sorted(FLOW_PREDICTIONS)}")
        if not (0.0 <= self.tau_grid_prob <= 1.0):
            raise ConfigError(f"tau_grid_prob must be in [0, 1], got {self.tau_grid_prob}")
        if not (0.0 < self.tau_scale <= 1.0) or self.tau_beta_alpha <= 0:
            raise ConfigError("tau_scale must be in (0, 1] and tau_beta_alpha > 0")
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise ConfigError(f"cameras must be non-empty and unique, got {self.cameras}")
        for cam in self.cameras:
            if cam not in CAMERAS:
                raise ConfigError(f"camera {cam!r} not in {CAMERAS}")
        self._check_layout()
        self._check_vlm()

    def _check_layout(self) -> None:
        covered = [False] * self.action_dim
        names = set()
        for e in self.action_layout:
            if e.name in names:
                raise ConfigError(f"action_layout: duplicate name {e.name!r}")
            names.add(e.name)
            if e.stop > self.action_dim:
                raise ConfigError(
                    f"action_layout[{e.name}]: slice {e.start}:{e.stop} beyond action_dim {self.action_dim}"
                )
            for i in range(e.start, e.stop):
                if covered[i]:
                    raise ConfigError(f"action_layout[{e.name}]: index {i} covered twice")
                covered[i] = True
        if not all(covered):
            missing = [i for i, c in enumerate(covered) if not c]
            raise ConfigError(f"action_layout leaves action indices {missing} uncovered")

    def _check_vlm(self) -> None:
        text = self.vlm.get("text_config")
        if not isinstance(text, dict) or not isinstance(self.vlm.get("vision_config"), dict):
            raise ConfigError("vlm must hold dicts text_config and vision_config")
        for key in ("hidden_size", "num_hidden_layers", "num_attention_heads",
                    "num_key_value_heads", "head_dim"):
            if key not in text:
                raise ConfigError(f"vlm.text_config.{key} is required")
        head_dim = text["head_dim"]
        if head_dim % 2:
            raise ConfigError(f"vlm.text_config.head_dim must be even, got {head_dim}")
        if self.dit.hidden_size != self.dit.num_attention_heads * head_dim:
            raise ConfigError(
                f"dit.hidden_size {self.dit.hidden_size} must be num_attention_heads "
                f"{self.dit.num_attention_heads} x the VLM's head_dim {head_dim}"
            )
        if self.dit.num_layers > text["num_hidden_layers"]:
            raise ConfigError(f"dit.num_layers {self.dit.num_layers} exceeds the VLM's "
                              f"{text['num_hidden_layers']} layers (DiT layer i reads VLM layer "
                              "L_vlm - L_dit + i)")
        if self.dit.num_attention_heads % text["num_key_value_heads"]:
            raise ConfigError(
                f"dit.num_attention_heads {self.dit.num_attention_heads} must be a multiple of the "
                f"VLM's num_key_value_heads {text['num_key_value_heads']} (shared KV heads)"
            )

    # --- derived quantities -------------------------------------------------------------
    @property
    def text(self) -> dict[str, Any]:
        return self.vlm["text_config"]

    @property
    def num_layers(self) -> int:
        return int(self.text["num_hidden_layers"])

    @property
    def dit_layers(self) -> int:
        return self.dit.num_layers or self.num_layers

    @property
    def head_dim(self) -> int:
        return int(self.text["head_dim"])

    @property
    def action_loss_mask(self) -> list[bool]:
        """Per action dimension: True where the layout does not mask it."""
        mask = [True] * self.action_dim
        for e in self.action_layout:
            if e.masked:
                for i in range(e.start, e.stop):
                    mask[i] = False
        return mask

    def replace(self, **changes: Any) -> XR1Config:
        return dataclasses.replace(self, **changes)

    # --- (de)serialisation ----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["action_layout"] = [_entry_dict(e) for e in self.action_layout]
        d["cameras"] = list(self.cameras)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "config") -> XR1Config:
        _check_keys(cls, d, source)
        _check_types(cls, d, source)
        d = dict(d)
        try:
            d["dit"] = _build(DiTConfig, d["dit"], f"{source}.dit")
            if "choice" in d:
                d["choice"] = _build(ChoiceConfig, d["choice"], f"{source}.choice")
            if "action_layout" in d:
                d["action_layout"] = tuple(
                    _build(LayoutEntry, e, f"{source}.action_layout[{i}]")
                    for i, e in enumerate(d["action_layout"])
                )
            if "cameras" in d:
                d["cameras"] = tuple(d["cameras"])
            return cls(**d)
        except (TypeError, KeyError, LayoutError) as e:
            raise ConfigError(f"{source}: {e}") from e


def _entry_dict(e: LayoutEntry) -> dict[str, Any]:
    """A layout entry as config.json holds it: arm and joint only where set (the model's own
    layouts set neither, so checkpoints keep the keys they always had)."""
    return {k: v for k, v in dataclasses.asdict(e).items()
            if not (k in ("arm", "joint") and v is None)}


def _check_keys(cls: type, d: Any, source: str) -> None:
    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected an object, got {type(d).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ConfigError(f"{source}: unknown keys {unknown}")
    required = [
        n for n, f in fields.items()
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    missing = sorted(set(required) - set(d))
    if missing:
        raise ConfigError(f"{source}: missing keys {missing}")


def _build(cls: type, d: Any, source: str) -> Any:
    _check_keys(cls, d, source)
    _check_types(cls, d, source)
    return cls(**d)


def _check_types(cls: type, d: dict[str, Any], source: str) -> None:
    """Reject values whose JSON type does not match the field's annotation (int vs str etc.)."""
    simple = {"int": int, "float": (int, float), "str": str, "bool": bool}
    for f in dataclasses.fields(cls):
        want = simple.get(str(f.type))
        if want is None or f.name not in d:
            continue
        v = d[f.name]
        bad = not isinstance(v, want) or (want is int and isinstance(v, bool))
        if isinstance(v, float) and not math.isfinite(v):
            bad = True
        if bad:
            raise ConfigError(f"{source}.{f.name}: expected {f.type}, got {type(v).__name__} {v!r}")
