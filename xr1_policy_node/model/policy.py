"""`Policy`: what the runtime calls. Normalised in, denormalised out, timings per stage.

infer() validates everything first (ValueError), then runs under one lock (thread-safe), and
never returns a non-finite action (NonFiniteActionError). The VLM prefix of the last observation
is kept, so a repeated call on the same observation (e.g. with a new committed prefix) skips
the VLM pass.
"""

from __future__ import annotations

import hashlib
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from .checkpoint import load_checkpoint
from .choice import ChoiceHead
from .config import XR1Config
from .modeling import XR1Model
from .norm import NormStats
from .observation import Observation, check_observation, check_prefix
from .prompt import Preprocessor

__all__ = ["NonFiniteActionError", "Policy", "PolicyOutput"]


class NonFiniteActionError(RuntimeError):
    """The model produced NaN or inf; the chunk is withheld."""


@dataclass(frozen=True)
class PolicyOutput:
    actions: np.ndarray  # (H, D) float32, denormalised, relative to the observation's state
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    prefix_cache_hit: bool = False  # the VLM pass was reused from the previous call


class Policy:
    def __init__(self, model: XR1Model, norm: NormStats, preprocessor: Preprocessor, seed: int = 0) -> None:
        cfg = model.cfg
        norm.check_shapes(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
        self.model = model.eval()
        self.cfg: XR1Config = cfg
        self.norm = norm
        self.pre = preprocessor
        self._lock = threading.Lock()
        self._gen = torch.Generator(device="cpu").manual_seed(seed)
        self._cached: tuple[bytes, object] | None = None  # (observation digest, Prefix)
        self._dim_mask = np.array(cfg.action_loss_mask, dtype=bool)

    @classmethod
    def from_checkpoint(cls, ckpt: Path | str, device: str = "cpu", dtype: str | None = None,
                        seed: int = 0) -> Policy:
        model, norm, tokenizer = load_checkpoint(ckpt, device=device, dtype=dtype)
        return cls(model, norm, Preprocessor(model.cfg, tokenizer), seed=seed)

    def infer(self, observation: Observation, instruction: str, prefix: np.ndarray | None = None,
              *, seed: int | None = None, head: str | None = None) -> PolicyOutput:
        """Action chunk for one observation. `prefix`: (P, D) committed actions, held fixed."""
        t0 = time.perf_counter()
        cfg = self.cfg
        images, state = check_observation(observation, cfg)
        self.pre.instruction_ids(instruction)  # validates
        fixed = check_prefix(prefix, cfg)
        head = head or cfg.inference_head
        if head not in ("flow", "choice"):
            raise ValueError(f"head must be 'flow' or 'choice', got {head!r}")
        if head == "choice" and self.model.choice_head is None:
            raise ValueError("this checkpoint has no Choice head (choice.num_candidates = 0)")
        with self._lock, torch.inference_mode():
            return self._infer(images, state, instruction, fixed, seed, head, t0)

    def _infer(self, images, state, instruction, fixed, seed, head, t0) -> PolicyOutput:
        cfg, model = self.cfg, self.model
        timings: dict[str, float] = {}
        last = [time.perf_counter()]

        sync = torch.cuda.synchronize if model.device.type == "cuda" else (lambda: None)

        def mark(name: str) -> None:
            sync()  # GPU work is asynchronous: time it where it finishes
            now = time.perf_counter()
            timings[name] = now - last[0]
            last[0] = now

        dev, dt = model.device, model.dtype
        digest = _digest(images, state, instruction)
        s = torch.from_numpy(self.norm.normalise_state(state))[None].to(dev)
        hit = self._cached is not None and self._cached[0] == digest
        inputs = None if hit else self.pre.batch([(images, instruction)]).to(dev, dt)
        mark("preprocess")
        if hit:
            prefix = self._cached[1]
        else:
            prefix = model.encode_prefix(inputs, s)
            self._cached = (digest, prefix)
        mark("vlm_prefix")
        if head == "choice":
            out = ChoiceHead.select(prefix.candidates, prefix.scores).float()
            mark("choice_head")
        else:
            gen = self._gen if seed is None else torch.Generator(device="cpu").manual_seed(seed)
            noise = cfg.noise_scale * torch.randn((1, cfg.chunk_size, cfg.action_dim),
                                                  generator=gen).to(dev)
            fixed_n = None if fixed is None else torch.from_numpy(self.norm.normalise_actions(fixed))[None].to(dev)
            t_dit = time.perf_counter()
            out, _ = model.sample(inputs, s, noise, fixed_n, prefix=prefix,
                                  on_event=lambda name: mark(name) if name != "vlm_prefix" else None)
            timings["dit_total"] = time.perf_counter() - t_dit
        actions_n = out[0].float().cpu().numpy()
        bad = ~np.isfinite(actions_n)
        if bad.any():
            steps = sorted({int(i) for i in np.nonzero(bad)[0]})
            raise NonFiniteActionError(f"model output has NaN/inf at chunk steps {steps}; chunk withheld")
        actions = self.norm.denormalise_actions(actions_n)
        actions[:, ~self._dim_mask] = 0.0  # masked dimensions carry nothing
        if fixed is not None:
            actions[: fixed.shape[0]] = fixed  # committed actions come back exactly as given
        mark("postprocess")
        timings["total"] = time.perf_counter() - t0
        return PolicyOutput(actions=actions.astype(np.float32), timings=timings, prefix_cache_hit=hit)


def _digest(images: dict[str, np.ndarray], state: np.ndarray, instruction: str) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for cam in sorted(images):
        h.update(cam.encode())
        h.update(np.asarray(images[cam].shape, dtype=np.int64).tobytes())
        h.update(images[cam].tobytes())
    h.update(state.tobytes())
    h.update(instruction.encode())
    return h.digest()
