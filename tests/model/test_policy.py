"""Policy.infer: input validation before compute, outputs, NaN guard, threads, heads, cache."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import torch

from xr1_policy_node.model import NonFiniteActionError, NormStats, Observation, Policy
from xr1_policy_node.model.config import LayoutEntry
from xr1_policy_node.model.prompt import Preprocessor

from .conftest import make_model, make_obs


@pytest.fixture(scope="module")
def policy(cfg, tokenizer):
    model = make_model(cfg, seed=11)
    return Policy(model, NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim),
                  Preprocessor(cfg, tokenizer))


def _obs(cfg, **changes):
    obs = make_obs(cfg, 0)
    images = dict(obs.images)
    images.update(changes.pop("images", {}))
    for k in changes.pop("drop", []):
        images.pop(k)
    return Observation(images=images, state=changes.pop("state", obs.state))


def _bad_cases(cfg):
    img = np.zeros((224, 224, 3), np.uint8)
    return {
        "missing view": (_obs(cfg, drop=["left_wrist"]), "go", None, "missing \\['left_wrist'\\]"),
        "extra view": (_obs(cfg, images={"top": img}), "go", None, "unexpected \\['top'\\]"),
        "float image": (_obs(cfg, images={"ego": img.astype(np.float32)}), "go", None, "must be uint8"),
        "gray image": (_obs(cfg, images={"ego": img[..., 0]}), "go", None, "\\(H, W, 3\\)"),
        "rgba image": (_obs(cfg, images={"ego": np.zeros((224, 224, 4), np.uint8)}), "go", None,
                       "\\(H, W, 3\\)"),
        "tiny image": (_obs(cfg, images={"ego": np.zeros((8, 224, 3), np.uint8)}), "go", None, "sides"),
        "huge image": (_obs(cfg, images={"ego": np.zeros((5000, 64, 3), np.uint8)}), "go", None, "sides"),
        "list image": (_obs(cfg, images={"ego": img.tolist()}), "go", None, "numpy array"),
        "short state": (_obs(cfg, state=np.zeros(cfg.state_dim - 1)), "go", None, "state has shape"),
        "nan state": (_obs(cfg, state=np.full(cfg.state_dim, np.nan)), "go", None, "NaN/inf"),
        "str state": (_obs(cfg, state=np.array(["a"] * cfg.state_dim)), "go", None, "numeric"),
        "empty instruction": (_obs(cfg), "", None, "instruction is empty"),
        "blank instruction": (_obs(cfg), "  \n ", None, "instruction is empty"),
        "long instruction": (_obs(cfg), "word " * 400, None, "max_instruction_tokens"),
        "special tokens": (_obs(cfg), "go <|image_pad|> now", None, "special tokens"),
        "not a str": (_obs(cfg), b"go", None, "must be a str"),
        "prefix dim": (_obs(cfg), "go", np.zeros((2, cfg.action_dim + 1)), "prefix has shape"),
        "prefix too long": (_obs(cfg), "go", np.zeros((cfg.max_prefix + 1, cfg.action_dim)), "max_prefix"),
        "prefix nan": (_obs(cfg), "go", np.full((2, cfg.action_dim), np.inf), "NaN/inf"),
    }


@pytest.mark.parametrize("case", list(_bad_cases(__import__("xr1_policy_node.model.presets",
                                                             fromlist=["tiny"]).tiny())))
def test_bad_input_is_a_value_error_before_compute(policy, cfg, case, monkeypatch):
    obs, instruction, prefix, message = _bad_cases(cfg)[case]

    def no_compute(*a, **k):
        raise AssertionError("compute started on bad input")

    monkeypatch.setattr(policy.model, "encode_prefix", no_compute)
    monkeypatch.setattr(policy.pre, "batch", no_compute)
    with pytest.raises(ValueError, match=message):
        policy.infer(obs, instruction, prefix)


def test_not_an_observation(policy):
    with pytest.raises(ValueError, match="expected an Observation"):
        policy.infer({"ego": None}, "go")


def test_output_shape_dtype_timings(policy, cfg):
    out = policy.infer(make_obs(cfg, 1), "pick up the red cube")
    assert out.actions.shape == (cfg.chunk_size, cfg.action_dim) == (30, 19)
    assert out.actions.dtype == np.float32 and np.all(np.isfinite(out.actions))
    want = {"preprocess", "vlm_prefix", "dit_total", "postprocess", "total",
            *(f"euler_step_{i}" for i in range(cfg.num_steps))}
    assert want <= set(out.timings)
    assert all(v >= 0 for v in out.timings.values())
    assert out.timings["total"] >= out.timings["vlm_prefix"] + out.timings["dit_total"]


def test_denormalises_with_the_checkpoint_stats(cfg, tokenizer):
    model = make_model(cfg, seed=11)
    ident = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    mean = np.linspace(-1, 1, cfg.chunk_size * cfg.action_dim).reshape(cfg.chunk_size, cfg.action_dim)
    std = np.full_like(mean, 3.0)
    scaled = NormStats(ident.state_q01, ident.state_q99, mean, std)
    obs = make_obs(cfg, 2)
    a = Policy(model, ident, Preprocessor(cfg, tokenizer)).infer(obs, "go", seed=3).actions
    b = Policy(model, scaled, Preprocessor(cfg, tokenizer)).infer(obs, "go", seed=3).actions
    assert np.allclose(b, a * 3.0 + mean, atol=1e-5)


def test_prefix_comes_back_unchanged(policy, cfg):
    rng = np.random.default_rng(4)
    prefix = rng.normal(size=(4, cfg.action_dim)).astype(np.float64) * 0.01
    out = policy.infer(make_obs(cfg, 3), "go", prefix=prefix, seed=5)
    assert np.array_equal(out.actions[:4], prefix.astype(np.float32))
    free = policy.infer(make_obs(cfg, 3), "go", seed=5)
    assert not np.array_equal(out.actions[4:], free.actions[4:])


def test_a_prefix_drifting_in_a_dimension_the_data_never_moved_is_read_as_still(cfg, tokenizer):
    """A waist the demos held still has std 0; the re-expressed committed prefix carries its
    drift (milliradians). The model must see what it was trained on there (0), not the drift
    divided by the 1e-6 floor."""
    ident = NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim)
    std = np.ones((cfg.chunk_size, cfg.action_dim))
    std[:, -1] = 0.0  # the last dimension never moved in the data
    norm = NormStats(ident.state_q01, ident.state_q99, np.zeros_like(std), std)
    policy = Policy(make_model(cfg, seed=11), norm, Preprocessor(cfg, tokenizer))
    still = np.full((3, cfg.action_dim), 0.01, np.float32)
    still[:, -1] = 0.0
    drift = still.copy()
    drift[:, -1] = 0.003
    obs = make_obs(cfg, 9)
    a = policy.infer(obs, "go", prefix=still, seed=4).actions
    b = policy.infer(obs, "go", prefix=drift, seed=4).actions
    np.testing.assert_array_equal(a[3:], b[3:])
    np.testing.assert_array_equal(b[:3], drift)  # the committed actions still come back as given
    normed = norm.normalise_actions(drift)
    assert np.all(normed[:, -1] == 0) and np.allclose(normed[:, :-1], 0.01)


def test_deterministic_with_seed_and_prefix_cache(policy, cfg):
    obs = make_obs(cfg, 6)
    a = policy.infer(obs, "go", seed=1)
    b = policy.infer(obs, "go", seed=1)
    assert b.prefix_cache_hit and b.timings["vlm_prefix"] < a.timings["vlm_prefix"] + 1.0
    assert np.array_equal(a.actions, b.actions)
    c = policy.infer(obs, "go", seed=2)
    assert not np.array_equal(a.actions, c.actions)
    d = policy.infer(obs, "go somewhere else", seed=1)
    assert not d.prefix_cache_hit and not np.array_equal(a.actions, d.actions)


def test_sampled_noise_two_inferences_of_one_observation_differ_and_are_finite(policy, cfg):
    assert cfg.noise_scale == 1.0  # served as the paper does: a sample of the flow
    obs = make_obs(cfg, 8)
    prefix = np.full((3, cfg.action_dim), 0.01, np.float32)
    a = policy.infer(obs, "go", prefix=prefix).actions  # no seed: fresh noise each call
    b = policy.infer(obs, "go", prefix=prefix).actions
    assert np.isfinite(a).all() and np.isfinite(b).all()
    np.testing.assert_array_equal(a[:3], prefix)  # the committed prefix stays clean ...
    np.testing.assert_array_equal(b[:3], prefix)
    assert np.abs(a[3:] - b[3:]).max() > 1e-4  # ... the rest is a new sample


def test_reseed_restarts_the_noise_of_unseeded_requests(policy, cfg):
    """Lock-step evaluation reseeds per episode: an episode's chunks then do not depend on
    how many requests the episodes before it made."""
    obs = make_obs(cfg, 9)
    policy.reseed(5)
    a = policy.infer(obs, "go").actions
    policy.infer(obs, "go")  # another episode's requests in between
    policy.reseed(5)
    b = policy.infer(obs, "go").actions
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, policy.infer(obs, "go").actions)


def test_noise_scale_zero_is_one_deterministic_chunk_per_observation(cfg, tokenizer):
    from xr1_policy_node.model.config import ConfigError

    model = make_model(cfg.replace(noise_scale=0.0), seed=11)
    pol = Policy(model, NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim),
                 Preprocessor(model.cfg, tokenizer))
    obs = make_obs(cfg, 6)
    a, b = pol.infer(obs, "go", seed=1).actions, pol.infer(obs, "go", seed=2).actions
    assert np.array_equal(a, b)  # the seed no longer matters
    assert not np.array_equal(a, pol.infer(make_obs(cfg, 7), "go", seed=1).actions)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="noise_scale"):
            cfg.replace(noise_scale=bad)


def test_thread_safe(policy, cfg):
    jobs = [(make_obs(cfg, 20 + i), f"task {i}", i) for i in range(4)]
    expected = [policy.infer(o, t, seed=s).actions for o, t, s in jobs]
    results: dict[int, np.ndarray] = {}
    errors = []

    def run(i):
        try:
            for _ in range(2):
                o, t, s = jobs[i]
                results[i] = policy.infer(o, t, seed=s).actions
        except Exception as e:  # noqa: BLE001 - surfaced below
            errors.append(e)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors
    for i in range(4):
        assert np.array_equal(results[i], expected[i])


def test_choice_head_is_a_single_pass_head(policy, cfg):
    obs = make_obs(cfg, 7)
    out = policy.infer(obs, "go", head="choice")
    assert not any(k.startswith("euler_step") for k in out.timings)
    inputs = policy.pre.batch([(obs.images, "go")])
    with torch.no_grad():
        p = policy.model.encode_prefix(inputs, torch.from_numpy(obs.state)[None])
    best = int(p.scores[0].argmin())
    assert np.allclose(out.actions, p.candidates[0, best].numpy(), atol=1e-6)
    with pytest.raises(ValueError, match="head"):
        policy.infer(obs, "go", head="magic")


def test_masked_dimensions_are_zero(cfg, tokenizer):
    layout = tuple(LayoutEntry(e.name, e.start, e.stop, e.kind, masked=e.name == "base_twist")
                   for e in cfg.action_layout)
    mcfg = cfg.replace(action_layout=layout)
    model = make_model(mcfg, seed=11)
    out = Policy(model, NormStats.identity(mcfg.state_dim, mcfg.chunk_size, mcfg.action_dim),
                 Preprocessor(mcfg, tokenizer)).infer(make_obs(mcfg, 8), "go")
    assert np.all(out.actions[:, 14:17] == 0.0) and np.any(out.actions[:, :14] != 0.0)


@pytest.mark.parametrize("where", ["dit", "choice"])
def test_non_finite_output_is_raised_not_returned(cfg, tokenizer, where):
    model = make_model(cfg, seed=11)
    with torch.no_grad():
        if where == "dit":
            model.action_expert.action_output_layer.layers[-1].weight[3, 0] = float("nan")
        else:
            model.choice_head.action_out.bias[5] = float("inf")
    policy = Policy(model, NormStats.identity(cfg.state_dim, cfg.chunk_size, cfg.action_dim),
                    Preprocessor(cfg, tokenizer))
    with pytest.raises(NonFiniteActionError, match="NaN/inf"):
        policy.infer(make_obs(cfg, 9), "go", head="flow" if where == "dit" else "choice")


def test_camera_subset_config(cfg, tokenizer):
    one = cfg.replace(cameras=("ego",))
    model = make_model(one, seed=1)
    policy = Policy(model, NormStats.identity(one.state_dim, one.chunk_size, one.action_dim),
                    Preprocessor(one, tokenizer))
    out = policy.infer(make_obs(one, 0), "go")
    assert out.actions.shape == (30, 19)
    with pytest.raises(ValueError, match="unexpected"):
        policy.infer(make_obs(cfg, 0), "go")
