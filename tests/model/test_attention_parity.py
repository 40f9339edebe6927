"""The DiT attention path, run with the VLM's own weights, reproduces the VLM's full forward."""

from __future__ import annotations

import torch

from xr1_policy_node.model.config import DiTConfig
from xr1_policy_node.model.dit import ActionExpert

from .conftest import make_obs

EXTRA = " then place it gently in the blue bowl"


def _vlm_as_dit(model) -> ActionExpert:
    """An action expert with the VLM's widths, its layer weights and identity modulation.

    The DiT's fused qkv has one K/V head per query head, the VLM's k/v projections are grouped:
    repeating each KV head's rows over its query group is the same attention (GQA).
    """
    text = model.model.config.text_config
    dit = ActionExpert(
        DiTConfig(hidden_size=text.hidden_size, intermediate_size=text.intermediate_size,
                  num_attention_heads=text.num_attention_heads, time_freq_dim=32),
        text, model.cfg.action_dim, model.cfg.state_dim,
    ).eval()
    group = text.num_attention_heads // text.num_key_value_heads
    hd = text.head_dim
    with torch.no_grad():
        for mine, theirs in zip(dit.layers, model.model.language_model.layers, strict=True):
            at, mlp = theirs.self_attn, theirs.mlp
            k, v = (w.view(-1, hd, w.shape[1]).repeat_interleave(group, 0).reshape(-1, w.shape[1])
                    for w in (at.k_proj.weight, at.v_proj.weight))
            mine.attn.qkv_proj.weight.copy_(torch.cat([at.q_proj.weight, k, v]))
            mine.attn.qkv_proj.bias.zero_()
            for name in ("o_proj", "q_norm", "k_norm"):
                getattr(mine.attn, name).load_state_dict(getattr(at, name).state_dict())
            for name in ("gate_proj", "up_proj", "down_proj"):
                getattr(mine.mlp, name).load_state_dict(getattr(mlp, name).state_dict())
            mine.input_layernorm.load_state_dict(theirs.input_layernorm.state_dict())
            mine.post_layernorm.load_state_dict(theirs.post_attention_layernorm.state_dict())
            mine.adaln_table.zero_()
            mine.adaln_table[2] = 1.0  # attention gate
            mine.adaln_table[5] = 1.0  # MLP gate
    return dit


def _full_forward(model, inputs, extra_ids: torch.Tensor, row: int) -> torch.Tensor:
    """Plain Qwen3VLModel over [prompt of sample `row` (unpadded), extra tokens]."""
    keep = inputs.attention_mask[row].bool()
    ids = torch.cat([inputs.input_ids[row][keep], extra_ids])[None]
    mm = (ids == model.cfg.vlm["image_token_id"]).int()
    n_img = model.cfg.cameras.__len__()
    grid = inputs.image_grid_thw[row * n_img:(row + 1) * n_img]
    patches = inputs.image_grid_thw.prod(-1).tolist()
    start = sum(patches[: row * n_img])
    pix = inputs.pixel_values[start:start + sum(patches[row * n_img:(row + 1) * n_img])]
    out = model.model(input_ids=ids, mm_token_type_ids=mm, pixel_values=pix, image_grid_thw=grid)
    return out.last_hidden_state[0, -len(extra_ids):]


def _dit_forward(model, dit, prefix, extra_ids, start_pos) -> torch.Tensor:
    """The DiT's layers (zero timestep conditioning) over token embeddings, causal, no gap."""
    b, t = start_pos.shape[0], len(extra_ids)
    x = model.model.get_input_embeddings()(extra_ids)[None].expand(b, -1, -1)
    pos = start_pos[:, None] + torch.arange(t)
    rope = dit.rotary(x, pos[None].expand(3, b, t))
    mask = ActionExpert.attention_mask(prefix.kv[0][0].shape[2], b, t - 2, prefix.ctx_mask, None,
                                       torch.zeros(b, dtype=torch.long), x.device)
    cond = torch.zeros(b, 6, x.shape[-1])
    for layer, kv in zip(dit.layers, prefix.kv, strict=True):
        x = layer(x, cond, rope, kv, mask)
    return model.model.language_model.norm(x)


@torch.no_grad()
def test_cached_attention_matches_full_forward(model, pre, cfg):
    dit = _vlm_as_dit(model)
    obs = make_obs(cfg, 1)
    inputs = pre.batch([(obs.images, "pick up the red cube")])
    prefix = model.encode_prefix(inputs, torch.from_numpy(obs.state)[None])
    # The DiT sees the prompt's K/V only: not the state or Choice Policy tokens after it.
    assert prefix.kv[0][0].shape[2] == inputs.input_ids.shape[1]
    extra = torch.tensor(pre._text(EXTRA))
    ref = _full_forward(model, inputs, extra, 0)
    got = _dit_forward(model, dit, prefix, extra, prefix.start_pos)[0]
    err = (got - ref).abs().max().item()
    assert err < 1e-5, err

    # M-RoPE: an image advances positions by its grid side, so the prompt length is wrong.
    assert prefix.start_pos.item() < inputs.input_ids.shape[1]
    wrong = _dit_forward(model, dit, prefix, extra, torch.tensor([inputs.input_ids.shape[1]]))[0]
    assert (wrong - ref).abs().max().item() > 1e-3


@torch.no_grad()
def test_parity_with_left_padded_batch(model, pre, cfg):
    """Prompts of different lengths in one batch: each row matches its own full forward."""
    dit = _vlm_as_dit(model)
    obs = [make_obs(cfg, 2, size=(160, 224)), make_obs(cfg, 3)]
    texts = ["open the drawer", "pick up the green sponge and wipe the whole table twice"]
    inputs = pre.batch([(o.images, t) for o, t in zip(obs, texts, strict=True)])
    assert (inputs.attention_mask == 0).any()
    states = torch.from_numpy(__import__("numpy").stack([o.state for o in obs]))
    prefix = model.encode_prefix(inputs, states)
    extra = torch.tensor(pre._text(EXTRA))
    got = _dit_forward(model, dit, prefix, extra, prefix.start_pos)
    for row in range(2):
        ref = _full_forward(model, inputs, extra, row)
        err = (got[row] - ref).abs().max().item()
        assert err < 1e-5, (row, err)
