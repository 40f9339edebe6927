"""XR-1 model: Qwen3-VL (transformers, unmodified) + Choice Policy head + DiT action expert.

One VLM pass over [vision-language prompt, state token, action queries, score queries] with the
cache on; the DiT then reads each layer's cached K/V of the prompt tokens only. State dict keys
of the VLM are Qwen3-VL's own (`model.language_model.*`, `model.visual.*`, `lm_head.weight`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn
from transformers import Qwen3VLConfig, Qwen3VLModel
from transformers.cache_utils import DynamicCache

from .choice import ChoiceHead
from .config import XR1Config
from .dit import KV, ActionExpert
from .flow import euler_integrate, velocity_from_sample
from .prompt import PrefixInputs

TORCH_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16, "float16": torch.float16}


def qwen3vl_config(cfg: XR1Config) -> Qwen3VLConfig:
    vcfg = Qwen3VLConfig(**cfg.vlm)
    vcfg._attn_implementation = "sdpa"
    vcfg.text_config._attn_implementation = "sdpa"
    vcfg.vision_config._attn_implementation = "sdpa"
    return vcfg


@dataclass
class Prefix:
    """What one VLM pass leaves for the DiT and the Choice Policy head."""

    kv: tuple[KV, ...]  # per layer, context (image + text) tokens only
    ctx_mask: torch.Tensor | None  # (B, L) bool, None when nothing is padded
    start_pos: torch.Tensor  # (B,) max(M-RoPE positions of the context) + 1
    candidates: torch.Tensor | None  # (B, K, H, D) Choice Policy chunks (normalised); None
    scores: torch.Tensor | None  # (B, K) predicted L1 errors         without a Choice head

    def repeat(self, n: int) -> Prefix:
        """The same context for n DiT samples per VLM sample (training: 4 taus per pass)."""
        if n == 1:
            return self
        rep = lambda t: t.repeat_interleave(n, dim=0)  # noqa: E731
        return Prefix(tuple((rep(k), rep(v)) for k, v in self.kv),
                      None if self.ctx_mask is None else rep(self.ctx_mask), rep(self.start_pos),
                      self.candidates, self.scores)


class XR1Model(nn.Module):
    def __init__(self, cfg: XR1Config) -> None:
        super().__init__()
        self.cfg = cfg
        vcfg = qwen3vl_config(cfg)
        text = vcfg.text_config
        self.model = Qwen3VLModel(vcfg)
        self.lm_head = nn.Linear(text.hidden_size, text.vocab_size, bias=False)
        if vcfg.tie_word_embeddings:
            self.lm_head.weight = self.model.language_model.embed_tokens.weight
        self.choice_head = (ChoiceHead(cfg.choice, text.hidden_size, cfg.state_dim, cfg.chunk_size,
                                       cfg.action_dim) if cfg.choice.num_candidates else None)
        self.action_expert = ActionExpert(cfg.dit, text, cfg.action_dim, cfg.state_dim,
                                          position_gap=cfg.position_gap)
        # The release multiplies the DiT's input actions by the action mask (absent dims -> 0).
        self.register_buffer("action_mask", torch.tensor(cfg.action_loss_mask, dtype=torch.float32),
                             persistent=False)

    @property
    def tied(self) -> bool:
        return self.lm_head.weight is self.model.language_model.embed_tokens.weight

    @property
    def dtype(self) -> torch.dtype:
        return self.lm_head.weight.dtype

    @property
    def flow_dtype(self) -> torch.dtype:
        """What the Euler steps accumulate in: float32, or the weights' dtype (the release)."""
        return self.dtype if self.cfg.flow_dtype == "model" else torch.float32

    @property
    def device(self) -> torch.device:
        return self.lm_head.weight.device

    # --- the VLM prefix ----------------------------------------------------------------------
    def vlm_hidden_states(self, inputs: PrefixInputs) -> torch.Tensor:
        """(B, L, W) the VLM's last hidden states over a prompt with its images, no cache:
        for losses and probes read off the VLM itself (encode_prefix serves the DiT)."""
        pos, _ = self.model.get_rope_index(inputs.input_ids, inputs.mm_token_type_ids,
                                           inputs.image_grid_thw,
                                           attention_mask=inputs.attention_mask)
        return self.model(input_ids=inputs.input_ids, attention_mask=inputs.attention_mask,
                          position_ids=pos, pixel_values=inputs.pixel_values,
                          image_grid_thw=inputs.image_grid_thw).last_hidden_state

    def encode_prefix(self, inputs: PrefixInputs, state: torch.Tensor) -> Prefix:
        """One VLM pass; state: (B, S) normalised."""
        ids = inputs.input_ids
        b, n_ctx = ids.shape
        padded = bool((inputs.attention_mask == 0).any())
        mask = inputs.attention_mask if padded else None
        pos_ctx, _ = self.model.get_rope_index(ids, inputs.mm_token_type_ids, inputs.image_grid_thw,
                                               attention_mask=mask)
        start = pos_ctx.amax(dim=(0, 2)) + 1  # (B,): an image advances positions by its side
        extra = (self.choice_head.tokens(state, self.dtype) if self.choice_head is not None
                 else torch.zeros(b, 0, self.model.config.text_config.hidden_size, dtype=self.dtype,
                                  device=ids.device))
        n_extra = extra.shape[1]
        pos_extra = (start[:, None] + torch.arange(n_extra, device=ids.device))[None].expand(3, b, -1)
        embeds = torch.cat([self.model.get_input_embeddings()(ids), extra], dim=1)
        full_mask = None
        if padded:
            full_mask = torch.cat([mask, mask.new_ones(b, n_extra)], dim=1)
        # Qwen3VLModel finds the image placeholders in inputs_embeds by their embedding.
        out = self.model(
            inputs_embeds=embeds, attention_mask=full_mask,
            position_ids=torch.cat([pos_ctx, pos_extra], dim=2),
            pixel_values=inputs.pixel_values, image_grid_thw=inputs.image_grid_thw,
            cache=DynamicCache(config=self.model.config.text_config), use_cache=True,
        )
        kv = tuple((layer.keys[:, :, :n_ctx], layer.values[:, :, :n_ctx]) for layer in out.cache.layers)
        cands, scores = (self.choice_head.read(out.last_hidden_state[:, n_ctx:])
                         if self.choice_head is not None else (None, None))
        return Prefix(kv, None if mask is None else mask.bool(), start, cands, scores)

    # --- the action expert ---------------------------------------------------------------------
    def flow_output(self, prefix: Prefix, state: torch.Tensor, noisy: torch.Tensor, tau: torch.Tensor,
                    prefix_len: torch.Tensor | int = 0, action_mask: torch.Tensor | None = None,
                    hidden: torch.Tensor | None = None) -> torch.Tensor:
        """The DiT's output (B, H, D), what cfg.flow_prediction says it predicts (the training
        target); tau (B,); zero on the first prefix_len (clean) actions."""
        mask = self.action_mask if action_mask is None else action_mask
        return self.action_expert(state.to(self.dtype), noisy.to(self.dtype), tau, prefix.kv,
                                  prefix.start_pos, prefix.ctx_mask, prefix_len, mask, hidden)

    def velocity(self, prefix: Prefix, state: torch.Tensor, noisy: torch.Tensor, tau: torch.Tensor,
                 prefix_len: torch.Tensor | int = 0, action_mask: torch.Tensor | None = None,
                 hidden: torch.Tensor | None = None) -> torch.Tensor:
        """Flow velocity (B, H, D) at (noisy, tau); zero on the first prefix_len (clean) actions."""
        out = self.flow_output(prefix, state, noisy, tau, prefix_len, action_mask, hidden)
        if self.cfg.flow_prediction == "velocity":
            return out
        plen = torch.as_tensor(prefix_len, device=noisy.device).expand(noisy.shape[0])
        keep = ActionExpert.free_actions(plen, noisy.shape[1]).to(out.dtype)
        return velocity_from_sample(out, noisy.to(out.dtype), tau) * keep

    def compile_dit(self, **options) -> None:
        """torch.compile the DiT step of the fast path (static shapes: one compile per prompt
        length and batch size; pad prompts to a fixed length to keep it at one)."""
        self._step = torch.compile(self.action_expert.step, **options)

    def _fast_field(self, prefix: Prefix, state: torch.Tensor, horizon: int, plen: torch.Tensor | int,
                    num_steps: int, dt: float):
        ex = self.action_expert
        inp = ex.prepare(state.to(self.dtype), horizon, prefix.kv, prefix.start_pos, prefix.ctx_mask, plen)
        taus = torch.arange(num_steps, device=state.device, dtype=torch.float32) * dt
        conds = ex.condition(taus.repeat_interleave(state.shape[0]))
        conds = conds.view(num_steps, state.shape[0], 6, -1)  # the adaLN input of each step
        step = getattr(self, "_step", None) or ex.step
        mask = self.action_mask.to(self.dtype)
        sample = self.cfg.flow_prediction == "sample"

        work = self.flow_dtype

        def field(x: torch.Tensor, tau: torch.Tensor, i: int) -> torch.Tensor:
            out = step(inp, x.to(self.dtype) * mask, conds[i]).to(work)
            if sample:  # the DiT gave the clean chunk: the straight path's velocity to it
                return velocity_from_sample(out, x.to(work), tau) * inp.keep.to(work)
            return out

        return field

    @torch.no_grad()
    def sample(
        self,
        inputs: PrefixInputs | None,  # may be None when `prefix` is given and not recomputed
        state: torch.Tensor,  # (B, S) normalised
        noise: torch.Tensor,  # (B, H, D)
        fixed: torch.Tensor | None = None,  # (B, P, D) normalised committed prefix
        num_steps: int | None = None,
        dt: float | None = None,
        recompute_prefix: bool = False,  # benchmark/check mode: a VLM pass at every step
        on_event: Callable[[str], None] | None = None,
        prefix: Prefix | None = None,
        fast: bool = True,  # positions, mask, sink/state tokens and the 5 modulations once
        prefix_len: torch.Tensor | None = None,  # (B,) per-sample lengths <= P (P: the longest)
    ) -> tuple[torch.Tensor, Prefix]:
        """Flow-matching actions (normalised, float32) from N(0, I) noise, and the prefix used.

        The Euler steps accumulate in `flow_dtype` (float32, or the weights' dtype as the
        release integrates); the result is returned as float32 either way.

        `fixed` holds the same P actions for every sample unless `prefix_len` gives each its own
        length (rows past it are padding, never read): the DiT already takes a per-sample prefix
        length (positions, the zero velocity of the clean prefix), the integrator holds each
        sample's own rows.
        """
        num_steps = self.cfg.num_steps if num_steps is None else num_steps
        dt = self.cfg.step_dt if dt is None else dt
        note = on_event or (lambda _name: None)
        if prefix is None:
            prefix = self.encode_prefix(inputs, state)
        note("vlm_prefix")

        plen = 0 if fixed is None else fixed.shape[1]
        if fixed is not None and prefix_len is not None:
            if prefix_len.shape != (noise.shape[0],) or int(prefix_len.max()) > plen or int(prefix_len.min()) < 0:
                raise ValueError(f"prefix_len {prefix_len.tolist()} must be (B,) lengths in [0, {plen}]")
            plen = prefix_len.to(noise.device)
        if recompute_prefix or not fast:  # eager: a full DiT pass a step
            def field(x: torch.Tensor, tau: torch.Tensor, step: int) -> torch.Tensor:
                p = self.encode_prefix(inputs, state) if recompute_prefix else prefix
                return self.velocity(p, state, x, tau, plen).to(self.flow_dtype)
        else:
            field = self._fast_field(prefix, state, noise.shape[1], plen, num_steps, dt)

        work = self.flow_dtype
        out = euler_integrate(field, noise.to(work), num_steps, dt,
                              None if fixed is None else fixed.to(work),
                              on_step=lambda i: note(f"euler_step_{i}"),
                              fixed_len=plen if isinstance(plen, torch.Tensor) else None)
        return out.float(), prefix
