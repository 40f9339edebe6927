"""A few fine-tuning steps from a checkpoint; a run killed after its last checkpoint and resumed
ends bit-identical to an uninterrupted one (weights, optimizer moments, loss history)."""

from __future__ import annotations

import json

import numpy as np
import torch
from safetensors.torch import load_file

from xr1_policy_node.data.dataset import build_arrays, norm_stats
from xr1_policy_node.data.reader import ReaderOptions, read_demos
from xr1_policy_node.model.checkpoint import load_checkpoint
from xr1_policy_node.train.loop import FineTuner, TrainOptions
from xr1_policy_node.train.preset import init_small_checkpoint, small_config

OPT = TrainOptions(steps=4, batch_size=2, lr=1e-3, warmup=2, ckpt_every=2, val_every=2,
                   val_samples=2, threads=1)


def _setup(tiny_demo, tmp_path):
    path, _, spec = tiny_demo
    demos = read_demos([path.parent], opt=ReaderOptions(require_success=False, min_samples=3))
    arrays = build_arrays(demos, small_config(vocab_size=64))
    idx = np.arange(len(arrays))
    norm = norm_stats(arrays.states, arrays.actions)
    init = init_small_checkpoint(tmp_path / "init", seed=3, instructions=arrays.instructions)
    return arrays, idx[:-2], idx[-2:], norm, init


def test_train_steps_change_weights_and_resume_is_bit_identical(tiny_demo, tmp_path):
    arrays, train_idx, val_idx, norm, init = _setup(tiny_demo, tmp_path)

    a = FineTuner(init, arrays, train_idx, val_idx, norm, tmp_path / "a", OPT)
    a.run(progress=False)
    assert a.step == 4 and len(a.history) == 4
    assert all(np.isfinite(h["total"]) for h in a.history)
    assert np.isfinite(a.history[1]["val_mse"]) and "val_mse" in a.history[3]
    before = load_file(str(init / "model.safetensors"))
    after = load_file(str(tmp_path / "a" / "last" / "model.safetensors"))
    assert any(not torch.equal(before[k], after[k]) for k in before)  # it trained

    b = FineTuner(init, arrays, train_idx, val_idx, norm, tmp_path / "b", OPT)
    b.run(progress=False, until=3)  # "killed" after step 3: the last checkpoint is step 2
    del b
    b2 = FineTuner(init, arrays, train_idx, val_idx, norm, tmp_path / "b", OPT)
    assert b2.step == 2  # at most the steps since the last checkpoint are lost
    b2.run(progress=False)

    for name in ("model.safetensors", "optimizer.safetensors"):
        wa = load_file(str(tmp_path / "a" / "last" / name))
        wb = load_file(str(tmp_path / "b" / "last" / name))
        assert wa.keys() == wb.keys()
        for k in wa:
            assert torch.equal(wa[k], wb[k]), f"{name}: {k} differs after resume"
    ha = json.loads((tmp_path / "a" / "last" / "train_state.json").read_text())["history"]
    hb = json.loads((tmp_path / "b" / "last" / "train_state.json").read_text())["history"]
    assert ha == hb
    assert (tmp_path / "a" / "loss.png").stat().st_size > 1000

    # the result is a plain policy checkpoint, with the data's norm stats in it
    model, loaded_norm, _ = load_checkpoint(tmp_path / "a" / "last")
    np.testing.assert_array_equal(loaded_norm.action_mean, norm.action_mean)
    assert model.cfg.name == "xr1-small" and model.cfg.state_dim == 38


def test_training_cli_from_a_checkpoint_dir_exports_a_servable_policy(tiny_demo, tmp_path):
    import pytest

    from xr1_policy_node.data.reader import DatasetError
    from xr1_policy_node.model import Observation, Policy
    from xr1_policy_node.train.__main__ import main

    path, _, spec = tiny_demo
    init = init_small_checkpoint(tmp_path / "init", seed=1, instructions=[spec.instruction])
    args = ["--data", str(path), "--init", str(init), "--out", str(tmp_path / "run"), "--steps", "2",
            "--batch-size", "2", "--val-episodes", "0", "--export", str(tmp_path / "policy")]
    # failed episodes are kept out by default; this 12-frame demo never placed the cube
    with pytest.raises(DatasetError, match="failed episode"):
        main(args)
    assert main([*args, "--include-failed", "--export-noise-scale", "0",
                 "--prefix-noise", "0.25", "--tau-grid", "0.5", "--flow-prediction", "sample",
                 "--loss", "release", "--view-qa", "0.5", "--view-qa-where", "0.5"]) == 0
    policy = Policy.from_checkpoint(tmp_path / "policy")
    assert policy.cfg.noise_scale == 0.0  # served from the prior's mean, as exported
    assert policy.cfg.prefix_noise_std == 0.25  # what it was trained with, on record
    assert policy.cfg.tau_grid_prob == 0.5
    assert (policy.cfg.flow_prediction, policy.cfg.loss) == ("sample", "release")
    assert policy.cfg.view_qa_weight == 0.5  # trained with questions about its views
    assert policy.cfg.view_qa_where == 0.5  # half of them asking where a cube is
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    assert history and all(np.isfinite(h["view_qa"]) for h in history)
    # a restart takes its own flags: the one copy of the init is rewritten, not kept as it was
    longer = list(args)
    longer[longer.index("--steps") + 1] = "3"  # one more step: it resumes, trains and saves
    assert main([*longer, "--include-failed", "--tau-grid", "0.25"]) == 0
    again = load_checkpoint(tmp_path / "policy")[0].cfg
    assert (again.tau_grid_prob, again.prefix_noise_std, again.flow_prediction, again.loss) == (
        0.25, 0.0, "velocity", "paper")
    assert [d.name for d in (tmp_path / "run").iterdir() if d.name.startswith("init")] == ["init_overrides"]
    assert load_checkpoint(init)[0].cfg.prefix_noise_std == 0.0  # the init is left as it was
    assert load_checkpoint(init)[0].cfg.tau_grid_prob == 0.0
    rng = np.random.default_rng(0)
    obs = Observation({c: rng.integers(0, 255, (224, 224, 3), dtype=np.uint8)
                       for c in ("ego", "left_wrist", "right_wrist")}, np.zeros(38))
    out = policy.infer(obs, spec.instruction)
    assert out.actions.shape == (30, 19) and np.all(np.isfinite(out.actions))
    # noise 0: the same observation gives the same chunk without a seed
    assert np.array_equal(out.actions, policy.infer(obs, spec.instruction).actions)


def test_a_later_stage_can_keep_its_init_norm_stats_and_take_short_bags(tiny_demo, tmp_path):
    """--norm-from-init: a stage that adds data (extra first frames) keeps what the actions
    of its init checkpoint mean; --min-samples decides which short bags are used."""
    import pytest

    from xr1_policy_node.data.reader import DatasetError
    from xr1_policy_node.model.checkpoint import load_norm_stats
    from xr1_policy_node.train.__main__ import main

    path, _, spec = tiny_demo
    init = init_small_checkpoint(tmp_path / "init", seed=1, instructions=[spec.instruction])
    base = ["--data", str(path), "--init", str(init), "--steps", "1", "--batch-size", "2",
            "--val-episodes", "0", "--include-failed"]
    assert main([*base, "--out", str(tmp_path / "own"), "--export", str(tmp_path / "own_p")]) == 0
    assert main([*base, "--out", str(tmp_path / "kept"), "--export", str(tmp_path / "kept_p"),
                 "--norm-from-init"]) == 0
    _, init_norm, _ = load_checkpoint(init)
    _, own, _ = load_checkpoint(tmp_path / "own_p")
    kept = load_norm_stats(tmp_path / "kept_p", load_checkpoint(init)[0].cfg)
    np.testing.assert_array_equal(kept.action_mean, init_norm.action_mean)
    np.testing.assert_array_equal(kept.action_std, init_norm.action_std)
    assert not np.array_equal(own.action_std, init_norm.action_std)  # the data's
    with pytest.raises(DatasetError):
        main([*base, "--out", str(tmp_path / "few"), "--min-samples", "1000"])
