"""train_step: loss composition, masks, and that a few hundred steps learn a conditioned task."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from xr1_policy_node.model import NormStats, Observation
from xr1_policy_node.model.prompt import Preprocessor
from xr1_policy_node.model.train import NTPBatch, TrainBatch, Trainer

from .conftest import make_model

COLOURS = [(220, 30, 30), (30, 30, 220)]
INSTRUCTIONS = ["move the arm left", "move the arm right"]


@pytest.fixture(scope="module")
def small_cfg(cfg):
    return cfg.replace(cameras=("ego",), max_pixels=64 * 64)  # 4 image tokens


def _targets(cfg) -> np.ndarray:
    t = np.linspace(0, 1, cfg.chunk_size)[:, None]
    d = np.arange(cfg.action_dim)[None] * 0.3
    return np.stack([np.sin(np.pi * (k + 1) * t + d) * (1 if k % 2 == 0 else -1)
                     for k in range(4)]).astype(np.float32)


def _sample(cfg, rng, k):
    """Condition k = (colour of the image, instruction) -> its own chunk."""
    colour, instr = k // 2, k % 2
    img = np.zeros((64, 64, 3), np.int64) + np.array(COLOURS[colour])
    img = np.clip(img + rng.integers(-20, 20, img.shape), 0, 255).astype(np.uint8)
    return Observation({"ego": img}, rng.uniform(-1, 1, cfg.state_dim).astype(np.float32)), INSTRUCTIONS[instr]


def _batch(cfg, rng, targets, b=8, **kw) -> TrainBatch:
    ks = rng.integers(0, 4, b)
    samples = [_sample(cfg, rng, k) for k in ks]
    return TrainBatch([s[0] for s in samples], [s[1] for s in samples], targets[ks], **kw)


def test_loss_terms_and_ntp_weight(small_cfg, tokenizer):
    model = make_model(small_cfg, seed=0)
    norm = NormStats.identity(small_cfg.state_dim, small_cfg.chunk_size, small_cfg.action_dim)
    trainer = Trainer(model, Preprocessor(small_cfg, tokenizer), norm, seed=0)
    rng = np.random.default_rng(0)
    ids = torch.tensor([tokenizer("pick up the cup")["input_ids"]])
    batch = _batch(small_cfg, rng, _targets(small_cfg), b=2, ntp=NTPBatch(ids, ids.clone()))
    with torch.no_grad():
        losses = trainer.losses(batch)
    total = losses["flow"] + losses["wta"] + losses["score"] + 0.1 * losses["ntp"]
    assert math.isclose(losses["total"].item(), total.item(), rel_tol=1e-6)
    assert losses["ntp"].item() > 5  # untrained LM over a 151k vocabulary: about ln(151936)=11.9
    # every action dimension masked: the action terms vanish, nothing is NaN
    batch.action_mask = np.zeros((2, small_cfg.action_dim), bool)
    batch.ntp = None
    with torch.no_grad():
        losses = trainer.losses(batch)
    assert losses["flow"].item() == 0.0 and losses["wta"].item() == 0.0
    with pytest.raises(ValueError, match="actions must be"):
        trainer.losses(TrainBatch(batch.observations, batch.instructions, batch.actions[:, :5]))


def test_train_steps_learn_an_image_and_instruction_conditioned_task(small_cfg, tokenizer):
    torch.manual_seed(0)
    model = make_model(small_cfg, seed=0, scramble=False)  # a fresh adaLN-Zero init
    model.model.language_model.embed_tokens.requires_grad_(False)  # 9.7 M rows: keeps the test fast
    norm = NormStats.identity(small_cfg.state_dim, small_cfg.chunk_size, small_cfg.action_dim)
    pre = Preprocessor(small_cfg, tokenizer)
    trainer = Trainer(model, pre, norm, lr=1e-3, seed=0)
    rng = np.random.default_rng(0)
    targets = _targets(small_cfg)
    hist = [trainer.train_step(_batch(small_cfg, rng, targets)) for _ in range(300)]
    flow = [h["flow"] for h in hist]
    first, last = np.mean(flow[:20]), np.mean(flow[-20:])
    assert last < 0.3 * first, (first, last)
    assert np.mean([h["wta"] for h in hist[-20:]]) < 0.5 * np.mean([h["wta"] for h in hist[:20]])

    # Sampling (5 Euler steps) gives each condition its own chunk, not the others'.
    model.eval()
    errors = np.zeros((4, 4))
    with torch.no_grad():
        for k in range(4):
            obs, instr = _sample(small_cfg, rng, k)
            inputs = pre.batch([(obs.images, instr)])
            noise = torch.randn((1, small_cfg.chunk_size, small_cfg.action_dim),
                                generator=torch.Generator().manual_seed(k))
            out, _ = model.sample(inputs, torch.from_numpy(obs.state)[None], noise)
            errors[k] = np.abs(out[0].numpy()[None] - targets).mean(axis=(1, 2))
    for k in range(4):
        others = np.delete(errors[k], k)
        assert errors[k, k] < 0.5 * others.min(), np.round(errors, 3)


def test_release_loss_recipe(small_cfg, tokenizer):
    """loss='release': 0.5 MSE + c FFT + 0.5 (WTA + score); with a prefix the MSE is weighted
    by a prefix-conditioned sample's error, and one prefix length is drawn per batch."""
    cfg = small_cfg.replace(loss="release", fft_weight=0.7, prefix_prob=1.0)
    model = make_model(cfg, seed=0)
    norm = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    trainer = Trainer(model, Preprocessor(cfg, tokenizer), norm, seed=0)
    plen = trainer._prefix_lengths(8)
    assert plen.min() == plen.max() >= 1
    batch = _batch(cfg, np.random.default_rng(0), _targets(cfg), b=2)
    with torch.no_grad():
        losses = trainer.losses(batch)
    want = 0.5 * losses["mse"] + 0.7 * losses["fft"] + 0.5 * (losses["wta"] + losses["score"])
    assert math.isclose(losses["total"].item(), want.item(), rel_tol=1e-6)
    assert losses["fft"].item() > 0 and losses["mse"].item() > 0
    out = trainer.train_step(batch)
    assert math.isfinite(out["total"])


def _flow_inputs(cfg, tokenizer, b: int):
    """One training-loss pass on a random batch; returns the batch and what the DiT was called
    with first: (x_t, tau, prefix lengths)."""
    model = make_model(cfg, seed=0)
    norm = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    trainer = Trainer(model, Preprocessor(cfg, tokenizer), norm, seed=0)
    seen = []
    flow_output = model.flow_output

    def spy(prefix, state, x, tau, plen, **kw):
        seen.append((x.detach().clone(), tau.detach().clone(), plen.clone()))
        return flow_output(prefix, state, x, tau, plen, **kw)

    model.flow_output = spy
    batch = _batch(cfg, np.random.default_rng(1), _targets(cfg), b=b)
    with torch.no_grad():
        trainer.losses(batch)
    return batch, seen[0]


@pytest.mark.parametrize("prediction", ["velocity", "sample"])
def test_the_flow_loss_compares_the_dit_output_with_what_the_config_says_it_predicts(
        small_cfg, tokenizer, prediction):
    """A DiT that outputs exactly its target scores zero flow loss; the other target does not."""
    cfg = small_cfg.replace(flow_prediction=prediction)
    model = make_model(cfg, seed=0)
    norm = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    trainer = Trainer(model, Preprocessor(cfg, tokenizer), norm, seed=0)
    batch = _batch(cfg, np.random.default_rng(1), _targets(cfg), b=2)
    a = torch.from_numpy(np.asarray(batch.actions, dtype=np.float32)).repeat_interleave(
        cfg.flow_samples_per_vlm_pass, 0)

    def oracle(prefix, state, x, tau, plen, **kw):
        t = tau[:, None, None]
        eps = (x - t * a) / (1 - t)  # the noise this x_t was made from (no clean prefix here)
        return a if prediction == "sample" else a - eps

    other = "velocity" if prediction == "sample" else "sample"
    with torch.no_grad():
        model.flow_output = oracle
        assert float(trainer.losses(batch)["flow"]) < 1e-6
        trainer.cfg = cfg.replace(flow_prediction=other)  # the same output read as the other
        assert float(trainer.losses(batch)["flow"]) > 0.1
    with pytest.raises(Exception, match="flow_prediction"):
        small_cfg.replace(flow_prediction="epsilon")


def test_tau_grid_trains_the_field_at_the_samplers_euler_points(small_cfg, tokenizer):
    cfg = small_cfg.replace(tau_grid_prob=1.0)
    _, (_, tau, _) = _flow_inputs(cfg, tokenizer, b=4)
    points = torch.arange(cfg.num_steps) * cfg.step_dt
    assert tau.numel() == 4 * cfg.flow_samples_per_vlm_pass
    assert all((points - t).abs().min() < 1e-6 for t in tau)
    with pytest.raises(Exception, match="tau_grid_prob"):
        small_cfg.replace(tau_grid_prob=1.5)


@pytest.mark.parametrize("std", [0.0, 0.5])
def test_prefix_noise_offsets_the_clean_prefix_the_dit_sees_by_one_offset_per_sample(
        small_cfg, tokenizer, std):
    cfg = small_cfg.replace(prefix_prob=1.0, prefix_hide_prob=0.0, prefix_noise_std=std)
    batch, (x, _, plen) = _flow_inputs(cfg, tokenizer, b=3)
    a = torch.from_numpy(np.asarray(batch.actions)).repeat_interleave(cfg.flow_samples_per_vlm_pass, 0)
    for i in range(x.shape[0]):
        p = int(plen[i])
        assert p >= 1
        diff = (x[i, :p] - a[i, :p]).numpy()
        if std == 0:
            assert np.array_equal(diff, np.zeros_like(diff))  # the expert's actions exactly
        else:
            assert np.allclose(diff, diff[:1], atol=1e-6)  # one offset over the whole prefix
            assert 0.05 < np.abs(diff[0]).mean() < 3 * std
    with pytest.raises(Exception, match="prefix_noise_std"):
        small_cfg.replace(prefix_noise_std=-0.1)
