"""The prefix K/V is computed once, reused unchanged, and holds no Choice Policy tokens."""

from __future__ import annotations

import pytest
import torch

from .conftest import make_obs


def _setup(model, pre, cfg, seed=0):
    obs = make_obs(cfg, seed)
    inputs = pre.batch([(obs.images, "stack the cups")])
    state = torch.from_numpy(obs.state)[None]
    noise = torch.randn((1, cfg.chunk_size, cfg.action_dim), generator=torch.Generator().manual_seed(seed))
    return inputs, state, noise


@torch.no_grad()
def test_cache_bit_identical_after_all_steps(model, pre, cfg):
    inputs, state, noise = _setup(model, pre, cfg)
    prefix = model.encode_prefix(inputs, state)
    before = [(k.clone(), v.clone()) for k, v in prefix.kv]
    calls = []
    real = model.encode_prefix
    model.encode_prefix = lambda *a, **k: calls.append(1) or real(*a, **k)
    try:
        out, used = model.sample(inputs, state, noise, prefix=prefix)
    finally:
        del model.encode_prefix
    assert calls == []  # no VLM pass during the 5 steps
    assert used is prefix
    for (k0, v0), (k1, v1) in zip(before, prefix.kv, strict=True):
        assert torch.equal(k0, k1) and torch.equal(v0, v1)
    assert torch.isfinite(out).all()


@torch.no_grad()
def test_cached_equals_recompute_per_step(model, pre, cfg):
    inputs, state, noise = _setup(model, pre, cfg, seed=1)
    cached, _ = model.sample(inputs, state, noise, fast=False)  # the same per-step arithmetic
    recomputed, _ = model.sample(inputs, state, noise, recompute_prefix=True)
    assert torch.equal(cached, recomputed)
    assert not torch.equal(cached, noise)  # the steps did move the sample


@torch.no_grad()
def test_dit_cannot_see_choice_policy_tokens(model, pre, cfg):
    inputs, state, noise = _setup(model, pre, cfg, seed=2)
    ref_prefix = model.encode_prefix(inputs, state)
    ref, _ = model.sample(inputs, state, noise, prefix=ref_prefix)
    head = model.choice_head
    saved = {k: v.clone() for k, v in head.state_dict().items()}
    try:
        gen = torch.Generator().manual_seed(5)
        for p in head.parameters():  # perturb the state token and the query tokens
            p.add_(torch.randn(p.shape, generator=gen))
        prefix = model.encode_prefix(inputs, state)
        out, _ = model.sample(inputs, state, noise, prefix=prefix)
    finally:
        head.load_state_dict(saved)
    # The perturbation reached the VLM's appended tokens...
    assert not torch.allclose(prefix.candidates, ref_prefix.candidates)
    assert not torch.allclose(prefix.scores, ref_prefix.scores)
    # ...but not the DiT: its context and output are bit-identical.
    for (k0, v0), (k1, v1) in zip(ref_prefix.kv, prefix.kv, strict=True):
        assert torch.equal(k0, k1) and torch.equal(v0, v1)
    assert torch.equal(out, ref)


@torch.no_grad()
def test_dit_output_depends_on_context(model, pre, cfg):
    """Guard for the test above: the DiT does read the prompt K/V it is given."""
    inputs, state, noise = _setup(model, pre, cfg, seed=3)
    other = pre.batch([(make_obs(cfg, 9).images, "stack the cups")])
    a, _ = model.sample(inputs, state, noise)
    b, _ = model.sample(other, state, noise)
    assert (a - b).abs().max() > 1e-4


@torch.no_grad()
def test_fast_path_equals_eager(model, pre, cfg):
    """The fast path (positions, masks, tokens and the 5 adaLN inputs computed once; the step
    compiled) gives the eager chunk: every step a DiT pass from scratch."""
    from .conftest import make_obs as _obs

    obs = _obs(cfg, 12)
    inputs = pre.batch([(obs.images, "stack the cups")])
    state = torch.from_numpy(obs.state)[None]
    noise = torch.randn(1, cfg.chunk_size, cfg.action_dim, generator=torch.Generator().manual_seed(1))
    fixed = torch.randn(1, 4, cfg.action_dim)
    eager, prefix = model.sample(inputs, state, noise, fixed, fast=False)
    fast, _ = model.sample(None, state, noise, fixed, prefix=prefix)
    assert torch.allclose(fast, eager, atol=1e-5), (fast - eager).abs().max()
    import copy

    compiled = copy.deepcopy(model)
    compiled.compile_dit(dynamic=False)
    out, _ = compiled.sample(None, state, noise, fixed, prefix=prefix)
    assert torch.allclose(out, eager, atol=1e-4), (out - eager).abs().max()


@torch.no_grad()
def test_a_prompt_padded_to_a_fixed_length_gives_the_same_chunk(model, pre, cfg):
    """Static shapes for compiled / graphed serving: left padding to prompt_length is masked."""
    from xr1_policy_node.model.prompt import Preprocessor

    from .conftest import make_obs as _obs

    obs = _obs(cfg, 13)
    state = torch.from_numpy(obs.state)[None]
    noise = torch.randn(1, cfg.chunk_size, cfg.action_dim, generator=torch.Generator().manual_seed(2))
    plain = pre.batch([(obs.images, "stack the cups")])
    n = plain.input_ids.shape[1]
    fixed = Preprocessor(cfg.replace(prompt_length=n + 37), pre.tok).batch([(obs.images, "stack the cups")])
    assert fixed.input_ids.shape[1] == n + 37 and int(fixed.attention_mask.sum()) == n
    a, _ = model.sample(plain, state, noise)
    b, _ = model.sample(fixed, state, noise)
    assert torch.allclose(a, b, atol=1e-4), (a - b).abs().max()
    with pytest.raises(ValueError, match="exceeds prompt_length"):
        Preprocessor(cfg.replace(prompt_length=n - 1), pre.tok).batch([(obs.images, "stack the cups")])
