"""Euler integration, tau sampling and committed-prefix handling."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from xr1_policy_node.model.flow import (
    euler_integrate,
    flow_target,
    grid_tau,
    noisy_actions,
    sample_tau,
    velocity_from_sample,
)

from .conftest import make_model, make_obs


def test_euler_lands_on_the_point_mass_flow():
    """The ideal field of a single data point a is (a - x) / (1 - tau); Euler is exact on it
    (up to the float32 timestep grid the integrator hands the field: 1e-7 relative)."""
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(2, 30, 19, dtype=torch.float64, generator=gen)
    x0 = torch.randn(2, 30, 19, dtype=torch.float64, generator=gen)
    for steps, dt in ((5, 0.2), (10, 0.1), (4, 0.25)):
        field = lambda x, tau, i: (a - x) / (1 - tau[:, None, None].double())  # noqa: E731
        out = euler_integrate(field, x0, steps, dt)
        assert torch.allclose(out, a, atol=1e-6)
        assert not torch.allclose(euler_integrate(field, x0, steps - 1, dt), a, atol=1e-2)


def test_euler_is_the_left_riemann_sum():
    c = torch.randn(1, 30, 19, dtype=torch.float64)
    seen = []

    def field(x, tau, i):
        seen.append((i, tau[0].item()))
        return c * tau[:, None, None].double()

    out = euler_integrate(field, torch.zeros_like(c), 5, 0.2)
    # sum_i dt * c * tau_i with tau_i = 0, .2, .4, .6, .8 -> 0.4 c (not the integral 0.5 c)
    assert torch.allclose(out, 0.4 * c, atol=1e-12)
    assert [i for i, _ in seen] == [0, 1, 2, 3, 4]
    assert np.allclose([t for _, t in seen], [0.0, 0.2, 0.4, 0.6, 0.8])


def test_fixed_prefix_held_and_one_tau_per_sample():
    fixed = torch.randn(3, 4, 19)
    taus = []

    def field(x, tau, i):
        taus.append(tau.clone())
        return torch.ones_like(x) * 7.0  # a field that does not zero the prefix

    out = euler_integrate(field, torch.randn(3, 30, 19), 5, 0.2, fixed=fixed)
    assert torch.equal(out[:, :4], fixed)
    for i, tau in enumerate(taus):
        assert tau.shape == (3,)  # the release's convention: one flow time per sample
        assert torch.allclose(tau, torch.full((3,), 0.2 * i))


def test_tau_distribution():
    gen = torch.Generator().manual_seed(0)
    tau = sample_tau(200_000, gen, alpha=1.5, scale=0.999)
    assert tau.min() >= 0 and tau.max() <= 0.999
    u = 1 - tau / 0.999
    # Beta(1.5, 1): mean 0.6, CDF u^1.5 -> P(u <= 0.5) = 0.3536
    assert abs(u.mean().item() - 0.6) < 0.005
    assert abs((u <= 0.5).float().mean().item() - 0.5**1.5) < 0.005


def test_grid_tau_puts_the_chosen_share_on_the_samplers_euler_points():
    gen = torch.Generator().manual_seed(0)
    tau = sample_tau(100_000, gen)
    assert grid_tau(tau, 0.0, 5, 0.2, gen) is tau  # off: untouched, nothing drawn
    out = grid_tau(tau, 0.5, 5, 0.2, gen)
    grid = torch.tensor([0.0, 0.2, 0.4, 0.6, 0.8])
    on = (out[:, None] - grid[None]).abs().min(dim=1).values < 1e-6
    assert abs(on.float().mean().item() - 0.5) < 0.01  # a Beta draw lands on a point ~never
    assert torch.equal(out[~on], tau[~on])
    counts = torch.stack([((out - g).abs() < 1e-6).sum() for g in grid]).float()
    assert (counts / counts.sum() - 0.2).abs().max() < 0.01  # each point alike
    assert grid_tau(tau, 1.0, 5, 0.2, gen).unique().numel() == 5


def test_noisy_actions_interpolates():
    a, eps = torch.full((2, 3, 1), 2.0), torch.full((2, 3, 1), -1.0)
    tau = torch.tensor([0.25, 1.0])
    x = noisy_actions(a, eps, tau)
    assert torch.allclose(x[0], torch.full((3, 1), 0.25 * 2 - 0.75))
    assert torch.equal(x[1], a[1])
    per_token = torch.tensor([[1.0, 0.0, 0.5]] * 2)
    x = noisy_actions(a, eps, per_token)
    assert torch.allclose(x[0, :, 0], torch.tensor([2.0, -1.0, 0.5]))


@torch.no_grad()
def test_model_sample_keeps_prefix(model, pre, cfg):
    obs = make_obs(cfg, 4)
    inputs = pre.batch([(obs.images, "wave")])
    state = torch.from_numpy(obs.state)[None]
    fixed = torch.randn(1, 5, cfg.action_dim)
    noise = torch.randn(1, cfg.chunk_size, cfg.action_dim)
    out, _ = model.sample(inputs, state, noise, fixed=fixed)
    assert torch.equal(out[:, :5], fixed)
    free, _ = model.sample(inputs, state, noise)
    assert not torch.equal(out[:, 5:], free[:, 5:])  # the rest is conditioned on the prefix


@torch.no_grad()
def test_step_count_and_dt_configurable(model, pre, cfg):
    obs = make_obs(cfg, 5)
    inputs = pre.batch([(obs.images, "wave")])
    state = torch.from_numpy(obs.state)[None]
    noise = torch.randn(1, cfg.chunk_size, cfg.action_dim)
    events = []
    model.sample(inputs, state, noise, num_steps=10, dt=0.1, on_event=events.append)
    assert events == ["vlm_prefix"] + [f"euler_step_{i}" for i in range(10)]


def test_a_predicted_sample_becomes_the_velocity_that_lands_on_it():
    gen = torch.Generator().manual_seed(3)
    a_hat, x = torch.randn(2, 2, 30, 19, generator=gen)
    tau = torch.tensor([0.0, 0.8])
    v = velocity_from_sample(a_hat, x, tau)
    for b in range(2):
        assert torch.allclose(x[b] + (1 - tau[b]) * v[b], a_hat[b], atol=1e-5)
    assert torch.isfinite(velocity_from_sample(a_hat, x, torch.ones(2))).all()  # floored, finite
    eps = torch.randn(30, 19, generator=gen)
    assert torch.equal(flow_target("sample", a_hat[0], eps), a_hat[0])
    assert torch.equal(flow_target("velocity", a_hat[0], eps), a_hat[0] - eps)


@torch.no_grad()
@pytest.mark.parametrize("fast", [True, False])
def test_sample_prediction_lands_on_the_dits_last_sample_whatever_the_noise(cfg, pre, fast):
    """With flow_prediction "sample" the sampler's last Euler step returns the DiT's last
    prediction: a DiT that ignores its noisy input gives one chunk for every noise draw (the
    point of the parametrisation), with the clean prefix held."""
    model = make_model(cfg.replace(flow_prediction="sample"), seed=2)
    chunk = torch.randn(1, cfg.chunk_size, cfg.action_dim, generator=torch.Generator().manual_seed(4))
    ex = model.action_expert
    ex.step = lambda inp, noisy, cond: chunk.to(noisy.dtype).expand(noisy.shape[0], -1, -1) * inp.keep
    obs = make_obs(cfg, 6)
    inputs = pre.batch([(obs.images, "wave")])
    state = torch.from_numpy(obs.state)[None]
    outs = [model.sample(inputs, state, torch.randn(1, cfg.chunk_size, cfg.action_dim,
                                                    generator=torch.Generator().manual_seed(k)),
                         fast=fast)[0] for k in range(2)]
    assert torch.allclose(outs[0], chunk, atol=1e-5) and torch.allclose(outs[1], chunk, atol=1e-5)
    fixed = torch.randn(1, 4, cfg.action_dim)
    held, _ = model.sample(inputs, state, torch.randn(1, cfg.chunk_size, cfg.action_dim), fixed, fast=fast)
    assert torch.equal(held[:, :4], fixed)
    assert torch.allclose(held[:, 4:], chunk[:, 4:], atol=1e-5)


@torch.no_grad()
def test_sample_prediction_fast_and_eager_paths_agree(cfg, pre):
    model = make_model(cfg.replace(flow_prediction="sample"), seed=5)
    obs = make_obs(cfg, 7)
    inputs = pre.batch([(obs.images, "wave")])
    state = torch.from_numpy(obs.state)[None]
    noise = torch.randn(1, cfg.chunk_size, cfg.action_dim, generator=torch.Generator().manual_seed(8))
    fixed = torch.randn(1, 3, cfg.action_dim, generator=torch.Generator().manual_seed(9))
    fast, _ = model.sample(inputs, state, noise, fixed)
    eager, _ = model.sample(inputs, state, noise, fixed, fast=False)
    assert torch.isfinite(fast).all()
    assert torch.allclose(fast, eager, atol=1e-4)
    velocity_model = make_model(cfg, seed=5)  # the same weights read as a velocity
    other, _ = velocity_model.sample(inputs, state, noise, fixed)
    assert not torch.allclose(fast[:, 3:], other[:, 3:], atol=1e-3)
