"""DiT action expert, in the shape of the Xiaomi-Robotics-1 release (so its weights load as-is).

Tokens [sink, state, a_1..a_H]; each layer attends to one VLM layer's cached prompt K/V (padding
masked) plus the DiT's own tokens under a causal mask. DiT layer i reads VLM layer
L_vlm - L_dit + i: the last L_dit layers when the VLM is deeper. Per layer: a fused qkv Linear
with bias, QK RMSNorm before M-RoPE, a SwiGLU MLP, and adaLN-single modulation (one shared
projection of the timestep embedding plus a learned (6, d) table per layer; modulate =
x * (1 + scale) + shift; gated residuals). tau is one scalar per sample. The actions after
the clean prefix sit `position_gap` further along M-RoPE, and the prefix's velocity is forced
to 0 so it leaves the integrator exactly as it came in.

Submodule names are the release's (`layers.i.attn.qkv_proj`, `sink`, `state_projector`,
`t_embedder`, `t_projector`, `action_output_layer`, ...): the converter only adds a prefix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from transformers import Qwen3VLTextConfig
from transformers.models.qwen3_vl.modeling_qwen3_vl import (
    Qwen3VLTextRMSNorm,
    Qwen3VLTextRotaryEmbedding,
    apply_rotary_pos_emb,
)

from .config import DiTConfig

KV = tuple[torch.Tensor, torch.Tensor]  # (keys, values), each (B, kv_heads, L, head_dim)


@dataclass(frozen=True)
class StepInputs:
    """What every Euler step of one observation shares (see ActionExpert.prepare)."""

    head: torch.Tensor  # (B, 2, d) sink and state tokens
    rope: tuple[torch.Tensor, torch.Tensor]  # M-RoPE cos, sin of the 2 + H tokens
    mask: torch.Tensor  # (B, 1, 2 + H, L + 2 + H) bool
    ctx: tuple[KV, ...]  # the VLM layers this DiT reads
    keep: torch.Tensor  # (B, H, 1): 0 on the clean prefix (its velocity is forced to 0)
NORM_EPS = 1e-6  # the release's RMSNorm epsilon, whatever the VLM's
TOKENS_BEFORE_ACTIONS = 2  # sink, state


def timestep_features(tau: torch.Tensor, dim: int, max_period: float = 10_000.0) -> torch.Tensor:
    """[cos, sin] features of tau * 1000 with frequencies exp(-ln(max_period) * k / (dim/2))."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, device=tau.device, dtype=torch.float32) / half
    )
    args = (tau.float() * 1000.0)[..., None] * freqs
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


class Projector(nn.Module):
    """Linear layers with GELU(tanh) between them; `layers.0`, `layers.2`, ... as in the release.

    Initialised by torch's fan-in default, not the release's N(0, 0.02): 0.02 suits width 1024
    (loaded weights overwrite it anyway) but starves a small DiT trained from scratch (measured:
    a 300-step conditioned task reached 0.62x its first loss with 0.02, 0.22x with fan-in).
    """

    def __init__(self, dim_in: int, dim_out: int, hidden: int | None = None, depth: int = 2,
                 bias: bool = False) -> None:
        super().__init__()
        hidden = dim_out if hidden is None else hidden
        dims = [dim_in] + [hidden] * (depth - 1) + [dim_out]
        mods: list[nn.Module] = []
        for i in range(depth):
            if i:
                mods.append(nn.GELU(approximate="tanh"))
            mods.append(nn.Linear(dims[i], dims[i + 1], bias=bias))
        self.layers = nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class TimestepEmbedder(nn.Module):
    """Sinusoidal features of tau -> Linear -> SiLU -> Linear (no biases)."""

    def __init__(self, freq_dim: int, d: int) -> None:
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = nn.Sequential(nn.Linear(freq_dim, d, bias=False), nn.SiLU(),
                                 nn.Linear(d, d, bias=False))

    def forward(self, tau: torch.Tensor) -> torch.Tensor:
        return self.mlp(timestep_features(tau, self.freq_dim).to(self.mlp[0].weight.dtype))


class Attention(nn.Module):
    def __init__(self, d: int, heads: int, head_dim: int) -> None:
        super().__init__()
        self.heads, self.head_dim = heads, head_dim
        self.qkv_proj = nn.Linear(d, 3 * heads * head_dim, bias=True)
        self.o_proj = nn.Linear(heads * head_dim, d, bias=False)
        self.q_norm = Qwen3VLTextRMSNorm(head_dim, eps=NORM_EPS)
        self.k_norm = Qwen3VLTextRMSNorm(head_dim, eps=NORM_EPS)

    def forward(self, x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor], ctx: KV,
                attn_mask: torch.Tensor | None) -> torch.Tensor:
        b, t, _ = x.shape
        q, k, v = self.qkv_proj(x).view(b, t, 3, self.heads, self.head_dim).unbind(2)
        q = self.q_norm(q).transpose(1, 2)
        k = self.k_norm(k).transpose(1, 2)
        v = v.transpose(1, 2)
        q, k = apply_rotary_pos_emb(q, k, *rope)
        # The cache has the VLM's KV heads: query head h reads cache head h // (heads / kv_heads).
        # The DiT's own K/V have one head per query head (the fused qkv is d -> 3d).
        cache_k, cache_v = (c.repeat_interleave(self.heads // c.shape[1], dim=1) for c in ctx)
        k = torch.cat([cache_k, k], dim=2)
        v = torch.cat([cache_v, v], dim=2)
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        return self.o_proj(att.transpose(1, 2).reshape(b, t, -1))


class MLP(nn.Module):
    def __init__(self, d: int, width: int) -> None:
        super().__init__()
        self.gate_proj = nn.Linear(d, width, bias=False)
        self.up_proj = nn.Linear(d, width, bias=False)
        self.down_proj = nn.Linear(width, d, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.down_proj(F.silu(self.gate_proj(x)) * self.up_proj(x))


class DiTLayer(nn.Module):
    def __init__(self, d: int, mlp: int, heads: int, head_dim: int) -> None:
        super().__init__()
        self.attn = Attention(d, heads, head_dim)
        self.mlp = MLP(d, mlp)
        self.input_layernorm = Qwen3VLTextRMSNorm(d, eps=NORM_EPS)
        self.post_layernorm = Qwen3VLTextRMSNorm(d, eps=NORM_EPS)
        self.adaln_table = nn.Parameter(torch.randn(6, d) / d**0.5)

    def forward(self, x: torch.Tensor, cond: torch.Tensor, rope, ctx: KV,
                attn_mask: torch.Tensor | None) -> torch.Tensor:
        """x (B, T, d); cond (B, 6, d): the shared timestep projection of each sample."""
        shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = (cond + self.adaln_table).chunk(6, dim=1)
        x = x + gate_a * self.attn(self.input_layernorm(x) * (1 + scale_a) + shift_a, rope, ctx, attn_mask)
        return x + gate_m * self.mlp(self.post_layernorm(x) * (1 + scale_m) + shift_m)


class ActionExpert(nn.Module):
    """Velocity field v(state, noisy chunk, tau | VLM context K/V)."""

    def __init__(self, cfg: DiTConfig, text: Qwen3VLTextConfig, action_dim: int, state_dim: int,
                 position_gap: int = 10) -> None:
        super().__init__()
        d = cfg.hidden_size
        heads = cfg.num_attention_heads
        if d != heads * text.head_dim:
            raise ValueError(f"dit.hidden_size {d} must be num_attention_heads {heads} x the VLM's "
                             f"head_dim {text.head_dim}")
        n_layers = cfg.num_layers or text.num_hidden_layers
        if n_layers > text.num_hidden_layers:
            raise ValueError(f"a {n_layers}-layer DiT needs a VLM at least as deep "
                             f"(it has {text.num_hidden_layers})")
        self.hidden_size = d
        self.position_gap = position_gap
        self.layers = nn.ModuleList(DiTLayer(d, cfg.intermediate_size, heads, text.head_dim)
                                    for _ in range(n_layers))
        self.sink = nn.Embedding(1, d)
        self.state_projector = Projector(state_dim, d)
        self.action_projector = Projector(action_dim, d)
        self.action_output_layer = Projector(d, action_dim, hidden=d)
        self.t_embedder = TimestepEmbedder(cfg.time_freq_dim, d)
        self.t_projector = Projector(d, 6 * d, depth=1, bias=True)
        # Same M-RoPE as the VLM (text positions: t = h = w), no parameters.
        self.rotary = Qwen3VLTextRotaryEmbedding(config=text)

    def condition(self, tau: torch.Tensor) -> torch.Tensor:
        """(B,) tau -> (B, 6, d) shared modulation, before each layer's table is added."""
        return self.t_projector(self.t_embedder(tau)).view(-1, 6, self.hidden_size)

    def positions(self, start_pos: torch.Tensor, horizon: int, prefix_len: torch.Tensor) -> torch.Tensor:
        """(B, 2 + H) M-RoPE positions: max(prompt) + 1 + j, plus the gap after the clean prefix."""
        t = TOKENS_BEFORE_ACTIONS + horizon
        j = torch.arange(t, device=start_pos.device)
        after = j[None] >= TOKENS_BEFORE_ACTIONS + prefix_len[:, None]
        return start_pos[:, None] + j[None] + self.position_gap * after.long()

    def prepare(
        self,
        state: torch.Tensor,  # (B, S) normalised
        horizon: int,
        ctx: Sequence[KV],  # one (K, V) per VLM layer, prompt tokens only
        start_pos: torch.Tensor,  # (B,) max(prompt M-RoPE positions) + 1
        ctx_mask: torch.Tensor | None = None,  # (B, L) bool, False for padding in the prompt
        prefix_len: torch.Tensor | int = 0,  # (B,) or one int: clean actions at the front
        hidden: torch.Tensor | None = None,  # (B, H) bool: prefix actions later tokens may not see
    ) -> StepInputs:
        """Everything of a DiT pass that does not change between Euler steps, computed once."""
        b = state.shape[0]
        if len(ctx) < len(self.layers):
            raise ValueError(f"got K/V of {len(ctx)} VLM layers for a {len(self.layers)}-layer DiT")
        ctx = tuple(ctx[len(ctx) - len(self.layers):])
        plen = torch.as_tensor(prefix_len, device=state.device).expand(b)
        pos = self.positions(start_pos, horizon, plen)
        head = torch.cat([self.sink.weight[None].expand(b, -1, -1), self.state_projector(state)[:, None]], 1)
        rope = self.rotary(head, pos[None].expand(3, b, -1))
        mask = self.attention_mask(ctx[0][0].shape[2], b, horizon, ctx_mask, hidden, plen, state.device)
        return StepInputs(head, rope, mask, ctx, self.free_actions(plen, horizon).to(head.dtype))

    @staticmethod
    def free_actions(prefix_len: torch.Tensor, horizon: int) -> torch.Tensor:
        """(B, H, 1) bool: True on the actions after each sample's clean prefix (the ones the
        flow moves; the prefix's velocity is forced to 0)."""
        j = torch.arange(horizon, device=prefix_len.device)
        return (j[None] >= prefix_len[:, None])[..., None]

    def step(self, inp: StepInputs, noisy: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """One velocity evaluation: noisy (B, H, D) already masked, cond (B, 6, d)."""
        x = torch.cat([inp.head, self.action_projector(noisy)], dim=1)
        for layer, kv in zip(self.layers, inp.ctx, strict=True):
            x = layer(x, cond, inp.rope, kv, inp.mask)
        return self.action_output_layer(x[:, -noisy.shape[1]:]) * inp.keep

    def forward(self, state, noisy, tau, ctx, start_pos, ctx_mask=None, prefix_len=0,
                action_mask=None, hidden=None) -> torch.Tensor:
        """Velocity for the H action tokens, (B, H, D); zero on the clean prefix. tau: (B,)."""
        inp = self.prepare(state, noisy.shape[1], ctx, start_pos, ctx_mask, prefix_len, hidden)
        if action_mask is not None:
            noisy = noisy * action_mask.to(noisy.dtype)
        return self.step(inp, noisy, self.condition(tau))

    @staticmethod
    def attention_mask(ctx_len: int, b: int, h: int, ctx_mask: torch.Tensor | None,
                       hidden: torch.Tensor | None, prefix_len: torch.Tensor,
                       device: torch.device) -> torch.Tensor:
        """bool (B, 1, T, L + T), True = attend: the prompt (no padding) + causal own tokens.

        `hidden` (training, the release's prefix dropout): the actions after the prefix do not
        see the marked prefix actions.
        """
        t = TOKENS_BEFORE_ACTIONS + h
        ctx_part = (torch.ones(b, ctx_len, dtype=torch.bool, device=device) if ctx_mask is None
                    else ctx_mask.bool())
        own = torch.ones(t, t, dtype=torch.bool, device=device).tril()[None].repeat(b, 1, 1)
        if hidden is not None:
            rows = torch.arange(t, device=device)[None] >= TOKENS_BEFORE_ACTIONS + prefix_len[:, None]
            cols = torch.cat([torch.zeros(b, TOKENS_BEFORE_ACTIONS, dtype=torch.bool, device=device),
                              hidden.bool()], dim=1)
            own &= ~(rows[:, :, None] & cols[:, None, :])
        return torch.cat([ctx_part[:, None, :].expand(b, t, ctx_len), own], dim=-1)[:, None]
