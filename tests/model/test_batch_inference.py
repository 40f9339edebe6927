"""Policy.infer_batch (#18 items 2-3): one VLM pass and one DiT sampling for B requests equal
B one-by-one infer calls with the same noise; bad items are named before compute; a NaN chunk
costs only its own item.

Tolerance: float32 on CPU, ATOL = 1e-5 on denormalised actions (left padding changes the
attention kernels' reduction order, nothing else; measured max difference ~1e-6).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from xr1_policy_node.model import NonFiniteActionError, NormStats, Observation, Policy
from xr1_policy_node.model.config import XR1Config
from xr1_policy_node.model.prompt import Preprocessor

from .conftest import make_model, make_obs

ATOL = 1e-5
SEEDS = [3, 4, 5]
# Token lengths differ (1, 11 and 3 words), so the shorter prompts are left-padded.
INSTRUCTIONS = ["go", "pick up the red cube and put it in the bin on the left", "stack the cups"]
SIZES = [(224, 224), (160, 192), (192, 224)]  # different image token counts too


def _norm(cfg: XR1Config) -> NormStats:
    """Not the identity, so normalising the prefix and denormalising the chunk are exercised."""
    rng = np.random.default_rng(0)
    q01 = rng.uniform(-2, -0.5, cfg.state_dim)
    return NormStats(q01, q01 + rng.uniform(1, 3, cfg.state_dim),
                     rng.normal(0, 0.3, (cfg.chunk_size, cfg.action_dim)),
                     rng.uniform(0.5, 2, (cfg.chunk_size, cfg.action_dim)))


@pytest.fixture(scope="module")
def policy(cfg, tokenizer):
    return Policy(make_model(cfg, seed=11), _norm(cfg), Preprocessor(cfg, tokenizer))


def _requests(cfg: XR1Config):
    obs = [make_obs(cfg, 20 + i, size) for i, size in enumerate(SIZES)]
    rng = np.random.default_rng(1)
    prefixes = [None, rng.normal(0, 0.5, (2, cfg.action_dim)).astype(np.float32),
                rng.normal(0, 0.5, (5, cfg.action_dim)).astype(np.float32)]
    return obs, list(INSTRUCTIONS), prefixes


def test_the_prompts_are_left_padded(policy):
    obs, ins, _ = _requests(policy.cfg)
    mask = policy.pre.batch([(o.images, i) for o, i in zip(obs, ins, strict=True)]).attention_mask
    lengths = mask.sum(1).tolist()
    assert len(set(lengths)) == 3 and mask[:, -1].all()  # three lengths, padding on the left


def test_batched_equals_one_by_one(policy):
    obs, ins, prefixes = _requests(policy.cfg)
    batched = policy.infer_batch(obs, ins, prefixes, seeds=SEEDS)
    assert len(batched) == 3
    for i, out in enumerate(batched):
        one = policy.infer(obs[i], ins[i], prefixes[i], seed=SEEDS[i])
        assert out.actions.shape == one.actions.shape and out.actions.dtype == np.float32
        diff = float(np.abs(out.actions - one.actions).max())
        assert diff <= ATOL, f"item {i}: batched differs from infer by {diff}"
        if prefixes[i] is not None:  # committed actions come back exactly as given
            assert np.array_equal(out.actions[: len(prefixes[i])], prefixes[i])
        assert out.batch_size == 3 and one.batch_size == 1 and not out.prefix_cache_hit
        assert set(out.timings) == set(one.timings) and out.timings["total"] > 0
    # per-batch timings, one copy each
    assert batched[0].timings == batched[2].timings and batched[0].timings is not batched[2].timings
    # the items really differ (the parity above is not between identical chunks)
    assert np.abs(batched[0].actions - batched[1].actions).max() > 1e-2


def test_one_item_equals_infer(policy):
    obs, ins, prefixes = _requests(policy.cfg)
    for i in (0, 2):
        [out] = policy.infer_batch([obs[i]], [ins[i]], [prefixes[i]], seeds=[SEEDS[i]])
        one = policy.infer(obs[i], ins[i], prefixes[i], seed=SEEDS[i])
        assert np.array_equal(out.actions, one.actions)


def test_without_seeds_the_noise_is_drawn_in_item_order(policy, cfg):
    cfg = policy.cfg
    obs, ins, prefixes = _requests(cfg)
    a = Policy(policy.model, policy.norm, policy.pre, seed=7)
    b = Policy(policy.model, policy.norm, policy.pre, seed=7)
    batched = a.infer_batch(obs, ins, prefixes)
    for i, out in enumerate(batched):
        assert np.abs(out.actions - b.infer(obs[i], ins[i], prefixes[i]).actions).max() <= ATOL


def test_choice_head_batched_equals_one_by_one(policy):
    obs, ins, prefixes = _requests(policy.cfg)
    batched = policy.infer_batch(obs, ins, prefixes, head="choice")
    for i, out in enumerate(batched):
        one = policy.infer(obs[i], ins[i], prefixes[i], head="choice")
        assert np.abs(out.actions - one.actions).max() <= ATOL


def test_a_bad_item_is_named_and_nothing_runs(policy, monkeypatch):
    cfg = policy.cfg
    obs, ins, prefixes = _requests(cfg)

    def no_compute(*a, **k):
        raise AssertionError("compute started on bad input")

    monkeypatch.setattr(policy.model, "encode_prefix", no_compute)
    monkeypatch.setattr(policy.pre, "batch", no_compute)
    wrong = Observation({**obs[1].images, "ego": np.zeros((224, 224, 4), np.uint8)}, obs[1].state)
    with pytest.raises(ValueError, match=r"batch item 1: image 'ego' must be \(H, W, 3\)"):
        policy.infer_batch([obs[0], wrong, obs[2]], ins, prefixes)
    with pytest.raises(ValueError, match="batch item 2: instruction is empty"):
        policy.infer_batch(obs, [ins[0], ins[1], " "], prefixes)
    with pytest.raises(ValueError, match="batch item 0: prefix has shape"):
        policy.infer_batch(obs, ins, [np.zeros((2, cfg.action_dim + 1))] + prefixes[1:])
    with pytest.raises(ValueError, match="must match"):
        policy.infer_batch(obs, ins[:2], prefixes)
    with pytest.raises(ValueError, match="2 seeds for 3"):
        policy.infer_batch(obs, ins, prefixes, seeds=[1, 2])
    with pytest.raises(ValueError, match="at least one"):
        policy.infer_batch([], [], [])


def test_a_non_finite_chunk_costs_only_its_item(policy, monkeypatch):
    obs, ins, prefixes = _requests(policy.cfg)
    good = policy.infer_batch(obs, ins, prefixes, seeds=SEEDS)
    sample = policy.model.sample

    def poisoned(*a, **k):
        out, prefix = sample(*a, **k)
        out = out.clone()
        out[1, 7] = float("nan")
        return out, prefix

    monkeypatch.setattr(policy.model, "sample", poisoned)
    outs = policy.infer_batch(obs, ins, prefixes, seeds=SEEDS)
    assert isinstance(outs[1], NonFiniteActionError) and "chunk steps [7]" in str(outs[1])
    for i in (0, 2):
        assert np.array_equal(outs[i].actions, good[i].actions)


def test_euler_holds_each_samples_own_prefix_rows():
    from xr1_policy_node.model.flow import euler_integrate

    fixed = torch.full((2, 4, 3), 7.0)
    out = euler_integrate(lambda x, tau, i: torch.ones_like(x), torch.zeros(2, 6, 3), 5, 0.2,
                          fixed, fixed_len=torch.tensor([1, 4]))
    assert torch.equal(out[0, :1], fixed[0, :1]) and torch.allclose(out[0, 1:], torch.ones(5, 3))
    assert torch.equal(out[1, :4], fixed[1]) and torch.allclose(out[1, 4:], torch.ones(2, 3))


def test_sample_refuses_prefix_lengths_past_the_padded_prefix(policy):
    cfg = policy.cfg
    obs = make_obs(cfg, 1)
    inputs = policy.pre.batch([(obs.images, "go")] * 2)
    state = torch.zeros(2, cfg.state_dim)
    with pytest.raises(ValueError, match="prefix_len"):
        policy.model.sample(inputs, state, torch.zeros(2, cfg.chunk_size, cfg.action_dim),
                            torch.zeros(2, 3, cfg.action_dim), prefix_len=torch.tensor([1, 4]))
