"""`Policy`: what the runtime calls. Normalised in, denormalised out, timings per stage.

infer() validates everything first (ValueError), then runs under one lock (thread-safe), and
never returns a non-finite action (NonFiniteActionError). The VLM prefix of the last observation
is kept, so a repeated call on the same observation (e.g. with a new committed prefix) skips
the VLM pass. infer_batch() serves B requests (e.g. B robots) with one VLM pass and one DiT
sampling; infer() is the same code with B = 1.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Sequence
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
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage (of the batch)
    prefix_cache_hit: bool = False  # the VLM pass was reused from the previous call
    batch_size: int = 1  # requests that shared this model pass (infer_batch); 1 for infer


@dataclass(frozen=True)
class _Request:
    """One validated request."""

    images: dict[str, np.ndarray]
    state: np.ndarray  # (S,) float32, raw
    instruction: str
    fixed: np.ndarray | None  # (P, D) float32 committed actions, raw; None when P = 0
    seed: int | None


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

    def reseed(self, seed: int) -> None:
        """Restart the noise drawn for requests that bring no seed of their own."""
        with self._lock:
            self._gen.manual_seed(seed)

    @classmethod
    def from_checkpoint(cls, ckpt: Path | str, device: str = "cpu", dtype: str | None = None,
                        seed: int = 0) -> Policy:
        model, norm, tokenizer = load_checkpoint(ckpt, device=device, dtype=dtype)
        return cls(model, norm, Preprocessor(model.cfg, tokenizer), seed=seed)

    def infer(self, observation: Observation, instruction: str, prefix: np.ndarray | None = None,
              *, seed: int | None = None, head: str | None = None) -> PolicyOutput:
        """Action chunk for one observation. `prefix`: (P, D) committed actions, held fixed."""
        t0 = time.perf_counter()
        req = self._request(observation, instruction, prefix, seed)
        head = self._head(head)
        with self._lock, torch.inference_mode():
            out = self._run([req], head, t0, cache=True)[0]
        if isinstance(out, NonFiniteActionError):
            raise out
        return out

    def infer_batch(self, observations: Sequence[Observation], instructions: Sequence[str],
                    prefixes: Sequence[np.ndarray | None], *, seeds: Sequence[int] | None = None,
                    head: str | None = None) -> list[PolicyOutput | NonFiniteActionError]:
        """Action chunks for B requests with one VLM pass and one batched DiT sampling.

        Every item is validated first: a bad one raises ValueError naming its index, and nothing
        runs. The B prompts are left-padded to the longest (Preprocessor.batch, as in training);
        prefixes may differ in length (None included) within one DiT pass (XR1Model.sample's
        per-sample `prefix_len`), so the batch is never split. With `seeds`, item i uses exactly
        the noise infer(..., seed=seeds[i]) draws; without, the policy's generator draws item
        0's noise first, as B infer calls in order would.

        Returns one entry per item, in order: a PolicyOutput, or, where that item's chunk came
        out NaN/inf, the NonFiniteActionError infer would have raised (returned, not raised,
        so the other items' chunks are kept). Timings are the batch's stages, copied to every
        output with batch_size = B. The last-observation VLM prefix cache of infer is neither
        read nor written here.
        """
        t0 = time.perf_counter()
        n = len(observations)
        if n == 0:
            raise ValueError("infer_batch needs at least one observation")
        if len(instructions) != n or len(prefixes) != n:
            raise ValueError(f"infer_batch got {n} observations, {len(instructions)} instructions "
                             f"and {len(prefixes)} prefixes; they must match")
        if seeds is not None and len(seeds) != n:
            raise ValueError(f"infer_batch got {len(seeds)} seeds for {n} observations")
        reqs = []
        for i in range(n):
            try:
                req = self._request(observations[i], instructions[i], prefixes[i],
                                    None if seeds is None else seeds[i])
                if self.cfg.prompt_length:  # Preprocessor.batch would refuse it, unnamed
                    length = len(self.pre.sample(req.images, req.instruction)[0])
                    if length > self.cfg.prompt_length:
                        raise ValueError(f"prompt of {length} tokens exceeds prompt_length "
                                         f"{self.cfg.prompt_length}")
            except ValueError as e:
                raise ValueError(f"batch item {i}: {e}") from e
            reqs.append(req)
        head = self._head(head)
        with self._lock, torch.inference_mode():
            return self._run(reqs, head, t0, cache=False)

    # --- validation ------------------------------------------------------------------------------
    def _request(self, observation, instruction, prefix, seed) -> _Request:
        images, state = check_observation(observation, self.cfg)
        self.pre.instruction_ids(instruction)  # validates
        return _Request(images, state, instruction, check_prefix(prefix, self.cfg), seed)

    def _head(self, head: str | None) -> str:
        head = head or self.cfg.inference_head
        if head not in ("flow", "choice"):
            raise ValueError(f"head must be 'flow' or 'choice', got {head!r}")
        if head == "choice" and self.model.choice_head is None:
            raise ValueError("this checkpoint has no Choice head (choice.num_candidates = 0)")
        return head

    # --- compute ---------------------------------------------------------------------------------
    def _run(self, reqs: list[_Request], head: str, t0: float,
             cache: bool) -> list[PolicyOutput | NonFiniteActionError]:
        model = self.model
        timings: dict[str, float] = {}
        last = [time.perf_counter()]

        sync = torch.cuda.synchronize if model.device.type == "cuda" else (lambda: None)

        def mark(name: str) -> None:
            sync()  # GPU work is asynchronous: time it where it finishes
            now = time.perf_counter()
            timings[name] = now - last[0]
            last[0] = now

        dev, dt = model.device, model.dtype
        digest = _digest(reqs[0].images, reqs[0].state, reqs[0].instruction) if cache else None
        s = torch.from_numpy(np.stack([self.norm.normalise_state(r.state) for r in reqs])).to(dev)
        hit = cache and self._cached is not None and self._cached[0] == digest
        inputs = None if hit else self.pre.batch([(r.images, r.instruction) for r in reqs]).to(dev, dt)
        mark("preprocess")
        if hit:
            prefix = self._cached[1]
        else:
            prefix = model.encode_prefix(inputs, s)
            if cache:
                self._cached = (digest, prefix)
        mark("vlm_prefix")
        if head == "choice":
            out = ChoiceHead.select(prefix.candidates, prefix.scores).float()
            mark("choice_head")
        else:
            noise = torch.cat([self._noise(r.seed) for r in reqs]).to(dev)
            fixed_n, plen = self._fixed(reqs)
            t_dit = time.perf_counter()
            out, _ = model.sample(inputs, s, noise, None if fixed_n is None else fixed_n.to(dev),
                                  prefix_len=plen, prefix=prefix,
                                  on_event=lambda name: mark(name) if name != "vlm_prefix" else None)
            timings["dit_total"] = time.perf_counter() - t_dit
        actions_n = out.float().cpu().numpy()
        chunks = [self._finish(actions_n[i], r.fixed) for i, r in enumerate(reqs)]
        mark("postprocess")
        timings["total"] = time.perf_counter() - t0
        return [c if isinstance(c, NonFiniteActionError) else
                PolicyOutput(actions=c, timings=dict(timings), prefix_cache_hit=hit, batch_size=len(reqs))
                for c in chunks]

    def _noise(self, seed: int | None) -> torch.Tensor:
        gen = self._gen if seed is None else torch.Generator(device="cpu").manual_seed(seed)
        return self.cfg.noise_scale * torch.randn((1, self.cfg.chunk_size, self.cfg.action_dim),
                                                  generator=gen)

    def _fixed(self, reqs: list[_Request]) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """Normalised committed prefixes padded to the longest, (B, P, D), and their lengths
        (B,) where they differ (None where every item has the same P)."""
        lens = [0 if r.fixed is None else r.fixed.shape[0] for r in reqs]
        p = max(lens)
        if p == 0:
            return None, None
        buf = np.zeros((len(reqs), p, self.cfg.action_dim), dtype=np.float32)
        for i, r in enumerate(reqs):
            if r.fixed is not None:
                buf[i, : lens[i]] = self.norm.normalise_actions(r.fixed)
        plen = None if len(set(lens)) == 1 else torch.tensor(lens)
        return torch.from_numpy(buf), plen

    def _finish(self, actions_n: np.ndarray, fixed: np.ndarray | None) -> np.ndarray | NonFiniteActionError:
        bad = ~np.isfinite(actions_n)
        if bad.any():
            steps = sorted({int(i) for i in np.nonzero(bad)[0]})
            return NonFiniteActionError(f"model output has NaN/inf at chunk steps {steps}; chunk withheld")
        actions = self.norm.denormalise_actions(actions_n)
        actions[:, ~self._dim_mask] = 0.0  # masked dimensions carry nothing
        if fixed is not None:
            actions[: fixed.shape[0]] = fixed  # committed actions come back exactly as given
        return actions.astype(np.float32)


def _digest(images: dict[str, np.ndarray], state: np.ndarray, instruction: str) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for cam in sorted(images):
        h.update(cam.encode())
        h.update(np.asarray(images[cam].shape, dtype=np.int64).tobytes())
        h.update(images[cam].tobytes())
    h.update(state.tobytes())
    h.update(instruction.encode())
    return h.digest()
