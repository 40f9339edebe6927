"""The DiT is the release's, pinned by behaviour: causality, the position gap, the clean prefix,
one tau per sample, the VLM/DiT layer pairing, and one layer against the equations."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from transformers import Qwen3VLTextConfig

from xr1_policy_node.model.config import DiTConfig
from xr1_policy_node.model.dit import ActionExpert, DiTLayer

torch.set_num_threads(1)
B, H, D, S, L = 2, 30, 19, 38, 12


def _text(layers: int = 4) -> Qwen3VLTextConfig:
    return Qwen3VLTextConfig(hidden_size=64, num_hidden_layers=layers, num_attention_heads=4,
                             num_key_value_heads=2, head_dim=16, intermediate_size=128,
                             rope_parameters={"rope_type": "default", "rope_theta": 5e6,
                                              "mrope_section": [2, 3, 3], "mrope_interleaved": True})


def _expert(dit_layers: int = 0, vlm_layers: int = 4, seed: int = 0) -> ActionExpert:
    torch.manual_seed(seed)
    ex = ActionExpert(DiTConfig(hidden_size=32, intermediate_size=128, num_attention_heads=2,
                                num_layers=dit_layers, time_freq_dim=32), _text(vlm_layers), D, S)
    with torch.no_grad():  # visible outputs
        for p in ex.action_output_layer.parameters():
            p.normal_(0, 0.3)
    return ex.eval()


def _ctx(layers: int = 4, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return [(torch.randn(B, 2, L, 16, generator=g), torch.randn(B, 2, L, 16, generator=g))
            for _ in range(layers)]


def _inputs(seed: int = 2):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(B, S, generator=g), torch.randn(B, H, D, generator=g),
            torch.tensor([0.2, 0.6]), torch.tensor([20, 25]))


@torch.no_grad()
def test_causal_a_later_action_does_not_change_an_earlier_velocity():
    ex, ctx = _expert(), _ctx()
    state, x, tau, start = _inputs()
    v = ex(state, x, tau, ctx, start)
    x2 = x.clone()
    x2[:, 17] += 3.0
    v2 = ex(state, x2, tau, ctx, start)
    assert torch.equal(v[:, :17], v2[:, :17])
    assert not torch.allclose(v[:, 17:], v2[:, 17:])


@torch.no_grad()
def test_positions_and_the_gap_after_the_prefix():
    ex = _expert()
    pos = ex.positions(torch.tensor([20, 25]), H, torch.tensor([0, 4]))
    # [sink, state] at max + 1 + j; the actions after the prefix 10 further on (all of them
    # when there is no prefix, as the release does)
    assert pos[0, :3].tolist() == [20, 21, 32]
    assert pos[1, :8].tolist() == [25, 26, 27, 28, 29, 30, 41, 42]
    state, x, tau, start = _inputs()
    ctx = _ctx()
    with_gap = ex(state, x, tau, ctx, start, prefix_len=4)
    ex.position_gap = 0
    no_gap = ex(state, x, tau, ctx, start, prefix_len=4)
    ex.position_gap = 10
    assert not torch.allclose(with_gap[:, 4:], no_gap[:, 4:])


@torch.no_grad()
def test_the_clean_prefix_has_zero_velocity():
    ex, ctx = _expert(), _ctx()
    state, x, tau, start = _inputs()
    v = ex(state, x, tau, ctx, start, prefix_len=torch.tensor([3, 6]))
    assert torch.all(v[0, :3] == 0) and torch.all(v[1, :6] == 0)
    assert torch.all(v[0, 3:].abs().sum(-1) > 0) and torch.all(v[1, 6:].abs().sum(-1) > 0)


@torch.no_grad()
def test_one_tau_per_sample():
    ex, ctx = _expert(), _ctx()
    state, x, tau, start = _inputs()
    both = ex(state, x, tau, ctx, start)
    for i in range(B):
        one = ex(state[i:i + 1], x[i:i + 1], tau[i:i + 1], [(k[i:i + 1], v[i:i + 1]) for k, v in ctx],
                 start[i:i + 1])
        assert torch.allclose(both[i], one[0], atol=1e-5)
    assert not torch.allclose(ex(state, x, tau.flip(0), ctx, start), both)


@torch.no_grad()
def test_a_shallower_dit_reads_the_vlms_last_layers():
    ex = _expert(dit_layers=2, vlm_layers=4)
    ctx = _ctx(4)
    state, x, tau, start = _inputs()
    v = ex(state, x, tau, ctx, start)
    assert torch.equal(v, ex(state, x, tau, ctx[2:], start))  # layers 2, 3 of 4
    assert not torch.allclose(v, ex(state, x, tau, ctx[:2] + ctx[:2], start))


@torch.no_grad()
def test_one_layer_against_the_equations():
    torch.manual_seed(5)
    d, heads, hd = 32, 2, 16
    layer = DiTLayer(d, 128, heads, hd).eval()
    with torch.no_grad():
        layer.attn.qkv_proj.bias.normal_(0, 0.1)
        for n in (layer.input_layernorm, layer.post_layernorm, layer.attn.q_norm, layer.attn.k_norm):
            n.weight.normal_(1, 0.1)
    t = 5
    x = torch.randn(1, t, d)
    cond = torch.randn(1, 6, d) * 0.3
    ck, cv = torch.randn(1, 1, L, hd), torch.randn(1, 1, L, hd)  # one KV head shared by both
    pos = torch.arange(t, dtype=torch.float32) + 40
    inv = 1.0 / (5e6 ** (torch.arange(0, hd, 2, dtype=torch.float32) / hd))
    ang = pos[:, None] * inv[None]
    cos, sin = torch.cat([ang.cos(), ang.cos()], -1)[None], torch.cat([ang.sin(), ang.sin()], -1)[None]
    mask = torch.cat([torch.ones(t, L, dtype=torch.bool), torch.ones(t, t, dtype=torch.bool).tril()], -1)
    got = layer(x, cond, (cos, sin), (ck, cv), mask[None, None])

    def rms(z, w):
        return w * z / torch.sqrt(z.pow(2).mean(-1, keepdim=True) + 1e-6)

    def rot(z):
        half = z.shape[-1] // 2
        return torch.cat([-z[..., half:], z[..., :half]], -1)

    shift_a, scale_a, gate_a, shift_m, scale_m, gate_m = (cond[0] + layer.adaln_table)
    h = rms(x[0], layer.input_layernorm.weight) * (1 + scale_a) + shift_a
    qkv = h @ layer.attn.qkv_proj.weight.T + layer.attn.qkv_proj.bias
    q, k, v = qkv.view(t, 3, heads, hd).unbind(1)
    q, k = rms(q, layer.attn.q_norm.weight), rms(k, layer.attn.k_norm.weight)  # before RoPE
    q, k = q * cos[0, :, None] + rot(q) * sin[0, :, None], k * cos[0, :, None] + rot(k) * sin[0, :, None]
    outs = []
    for i in range(heads):
        keys = torch.cat([ck[0, 0], k[:, i]])
        vals = torch.cat([cv[0, 0], v[:, i]])
        att = (q[:, i] @ keys.T) / math.sqrt(hd)
        att = att.masked_fill(~mask, float("-inf")).softmax(-1)
        outs.append(att @ vals)
    x1 = x[0] + gate_a * (torch.cat(outs, -1) @ layer.attn.o_proj.weight.T)
    h = rms(x1, layer.post_layernorm.weight) * (1 + scale_m) + shift_m
    mlp = (F.silu(h @ layer.mlp.gate_proj.weight.T) * (h @ layer.mlp.up_proj.weight.T)) @ layer.mlp.down_proj.weight.T
    want = x1 + gate_m * mlp
    assert torch.allclose(got[0], want, atol=1e-5), (got[0] - want).abs().max()


def test_state_dict_names_are_the_releases():
    keys = set(_expert().state_dict())
    for k in ("sink.weight", "state_projector.layers.0.weight", "state_projector.layers.2.weight",
              "action_projector.layers.2.weight", "action_output_layer.layers.2.weight",
              "t_embedder.mlp.0.weight", "t_embedder.mlp.2.weight", "t_projector.layers.0.bias",
              "layers.0.attn.qkv_proj.bias", "layers.0.attn.o_proj.weight", "layers.0.attn.q_norm.weight",
              "layers.0.mlp.gate_proj.weight", "layers.0.post_layernorm.weight", "layers.0.adaln_table"):
        assert k in keys, k
    assert "layers.0.attn.o_proj.bias" not in keys and "state_projector.layers.0.bias" not in keys
