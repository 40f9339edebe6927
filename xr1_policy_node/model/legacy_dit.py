"""xr1's earlier DiT (checkpoint format 1), kept only to serve `checkpoints/xr1-small` until it is
retrained on the release's DiT (model/dit.py); nothing new is trained on it. Selected by a
config with `dit.cond_dim > 0`. Remove it with the last format-1 checkpoint.

Layer i attends to the VLM's layer-i K/V of the context plus its own K/V.

Each layer is a Qwen3 decoder layer (RMSNorm, QK-norm, RoPE, GQA, SwiGLU) with adaLN-Zero
modulation. The modulation is "adaLN-single" (PixArt-alpha): one shared projection of the
timestep embedding plus a learned per-layer table. A full per-layer adaLN (6 d^2 per layer) would
put the 2B DiT 38% above the paper's 470 M, which is exactly 16 d^2 per layer.

With shift = scale = 0 and gate = 1 a layer is numerically the Qwen3 decoder layer, which is what
the parity test uses to check the attention path against the VLM's own forward.
"""

from __future__ import annotations

from collections.abc import Sequence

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
from .dit import timestep_features

KV = tuple[torch.Tensor, torch.Tensor]  # (keys, values), each (B, kv_heads, L, head_dim)


class LegacyTimestepEmbedder(nn.Module):
    def __init__(self, freq_dim: int, cond_dim: int) -> None:
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = nn.Sequential(nn.Linear(freq_dim, cond_dim), nn.SiLU(), nn.Linear(cond_dim, cond_dim))

    def forward(self, tau: torch.Tensor) -> torch.Tensor:
        feats = timestep_features(tau, self.freq_dim).to(self.mlp[0].weight.dtype)
        return self.mlp(feats)


class LegacyDiTLayer(nn.Module):
    """One action-expert layer. Parameter names follow Qwen3's decoder layer."""

    def __init__(self, d: int, mlp: int, heads: int, kv_heads: int, head_dim: int, eps: float) -> None:
        super().__init__()
        self.heads, self.kv_heads, self.head_dim = heads, kv_heads, head_dim
        self.input_layernorm = Qwen3VLTextRMSNorm(d, eps=eps)
        self.post_attention_layernorm = Qwen3VLTextRMSNorm(d, eps=eps)
        self.q_proj = nn.Linear(d, heads * head_dim, bias=False)
        self.k_proj = nn.Linear(d, kv_heads * head_dim, bias=False)
        self.v_proj = nn.Linear(d, kv_heads * head_dim, bias=False)
        self.o_proj = nn.Linear(heads * head_dim, d, bias=False)
        self.q_norm = Qwen3VLTextRMSNorm(head_dim, eps=eps)
        self.k_norm = Qwen3VLTextRMSNorm(head_dim, eps=eps)
        self.gate_proj = nn.Linear(d, mlp, bias=False)
        self.up_proj = nn.Linear(d, mlp, bias=False)
        self.down_proj = nn.Linear(mlp, d, bias=False)
        # Per-layer adaLN table (shift, scale, gate) x (attention, MLP); zero -> identity block.
        self.ada_table = nn.Parameter(torch.zeros(6, d))

    def forward(
        self,
        x: torch.Tensor,  # (B, T, d)
        mod: torch.Tensor,  # (B, T, 6, d) shared modulation of each token's timestep
        rope: tuple[torch.Tensor, torch.Tensor],
        ctx: KV,  # this layer's VLM K/V of the context, (B, kv, L, hd)
        attn_mask: torch.Tensor | None,  # bool (B, 1, T, L + T), True = attend
    ) -> torch.Tensor:
        shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = (mod + self.ada_table).unbind(2)
        b, t, _ = x.shape
        h = self.input_layernorm(x) * (1 + scale_a) + shift_a
        q = self.q_norm(self.q_proj(h).view(b, t, self.heads, self.head_dim)).transpose(1, 2)
        k = self.k_norm(self.k_proj(h).view(b, t, self.kv_heads, self.head_dim)).transpose(1, 2)
        v = self.v_proj(h).view(b, t, self.kv_heads, self.head_dim).transpose(1, 2)
        cos, sin = rope
        q, k = apply_rotary_pos_emb(q, k, cos, sin)
        keys = torch.cat([ctx[0], k], dim=2)
        values = torch.cat([ctx[1], v], dim=2)
        att = F.scaled_dot_product_attention(
            q, keys, values, attn_mask=attn_mask, enable_gqa=self.heads != self.kv_heads
        )
        x = x + gate_a * self.o_proj(att.transpose(1, 2).reshape(b, t, -1))
        h = self.post_attention_layernorm(x) * (1 + scale_m) + shift_m
        return x + gate_m * self.down_proj(F.silu(self.gate_proj(h)) * self.up_proj(h))


class LegacyActionExpert(nn.Module):
    """Velocity field v(state, noisy chunk, tau | VLM context K/V)."""

    def __init__(self, cfg: DiTConfig, text: Qwen3VLTextConfig, action_dim: int, state_dim: int) -> None:
        super().__init__()
        d = cfg.hidden_size
        self.hidden_size = d
        self.state_in = nn.Linear(state_dim, d)
        self.action_in = nn.Linear(action_dim, d)
        self.time_embed = LegacyTimestepEmbedder(cfg.time_freq_dim, cfg.cond_dim)
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(cfg.cond_dim, 6 * d))
        self.layers = nn.ModuleList(
            LegacyDiTLayer(d, cfg.intermediate_size, cfg.num_attention_heads, text.num_key_value_heads,
                     text.head_dim, text.rms_norm_eps)
            for _ in range(text.num_hidden_layers)
        )
        self.norm = Qwen3VLTextRMSNorm(d, eps=text.rms_norm_eps)
        self.final_modulation = nn.Sequential(nn.SiLU(), nn.Linear(cfg.cond_dim, 2 * d))
        self.action_out = nn.Linear(d, action_dim)
        # Same M-RoPE as the VLM (text positions: t = h = w), no parameters.
        self.rotary = Qwen3VLTextRotaryEmbedding(config=text)
        self.reset_adaln()

    def reset_adaln(self) -> None:
        """adaLN-Zero: every block starts as the identity and the output at zero."""
        for lin in (self.modulation[1], self.final_modulation[1], self.action_out):
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)
        for layer in self.layers:
            nn.init.zeros_(layer.ada_table)

    def embed(self, state: torch.Tensor, noisy: torch.Tensor) -> torch.Tensor:
        """Tokens [state, a_1..a_H]: (B, 1 + H, d)."""
        return torch.cat([self.state_in(state)[:, None], self.action_in(noisy)], dim=1)

    def backbone(
        self,
        x: torch.Tensor,  # (B, T, d) input tokens
        cond: torch.Tensor,  # (B, T, cond_dim) timestep embedding per token
        ctx: Sequence[KV],  # one (K, V) per layer, context tokens only
        start_pos: torch.Tensor,  # (B,) first RoPE position = max(context M-RoPE positions) + 1
        ctx_mask: torch.Tensor | None = None,  # (B, L) bool, False for padding in the context
        causal: bool = False,  # causal among own tokens (only for checks against the VLM)
    ) -> torch.Tensor:
        if len(ctx) != len(self.layers):
            raise ValueError(f"got K/V of {len(ctx)} layers for a {len(self.layers)}-layer DiT")
        b, t, _ = x.shape
        pos = start_pos[:, None] + torch.arange(t, device=x.device)
        rope = self.rotary(x, pos[None].expand(3, b, t))
        mod = self.modulation(cond).view(b, t, 6, self.hidden_size)
        attn_mask = self._mask(ctx[0][0].shape[2], b, t, ctx_mask, causal, x.device)
        for layer, kv in zip(self.layers, ctx, strict=True):
            x = layer(x, mod, rope, kv, attn_mask)
        return x

    def forward(self, state, noisy, tau_tokens, ctx, start_pos, ctx_mask=None) -> torch.Tensor:
        """Velocity for the H action tokens, (B, H, D). tau_tokens: (B, H) per-token timestep."""
        x = self.embed(state, noisy)
        # The state token is clean information: it gets tau = 1.
        tau = torch.cat([torch.ones_like(tau_tokens[:, :1]), tau_tokens], dim=1)
        cond = self.time_embed(tau)
        h = self.backbone(x, cond, ctx, start_pos, ctx_mask)
        shift, scale = self.final_modulation(cond).view(*h.shape[:2], 2, -1).unbind(2)
        return self.action_out(self.norm(h) * (1 + scale) + shift)[:, 1:]

    @staticmethod
    def _mask(ctx_len: int, b: int, t: int, ctx_mask: torch.Tensor | None, causal: bool,
              device: torch.device) -> torch.Tensor | None:
        if ctx_mask is None and not causal:
            return None  # the fast path: every token sees the whole context and each other
        ctx_part = (torch.ones(b, ctx_len, dtype=torch.bool, device=device) if ctx_mask is None
                    else ctx_mask.bool())
        ctx_part = ctx_part[:, None, None, :].expand(b, 1, t, ctx_len)
        own = (torch.ones(t, t, dtype=torch.bool, device=device).tril() if causal
               else torch.ones(t, t, dtype=torch.bool, device=device))
        return torch.cat([ctx_part, own[None, None].expand(b, 1, t, t)], dim=-1)
