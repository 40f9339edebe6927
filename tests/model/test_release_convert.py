"""The converter on a synthetic release checkpoint in the release's exact container and names."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open

from xr1_policy_node.model.__main__ import main
from xr1_policy_node.model.checkpoint import CheckpointError, load_checkpoint
from xr1_policy_node.model.convert import ConvertError, convert
from xr1_policy_node.model.policy import Policy

from .conftest import make_obs
from .release_fixture import MARKER, make_release_run

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    root = tmp_path_factory.mktemp("release")
    run, model, st = make_release_run(root)
    out = root / "converted"
    report = convert(run, out, vlm_config=root / "vlm_config.json")
    return root, run, model, st, out, report


def _weights(out: Path) -> dict[str, torch.Tensor]:
    with safe_open(str(out / "model.safetensors"), "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 - safe_open API


def test_every_key_is_mapped_or_listed_as_dropped(release):
    _, run, model, _, out, report = release
    src = torch.load(run / "last.ckpt/checkpoint/mp_rank_00_model_states.pt", weights_only=True)["module"]
    dropped = sum(d["tensors"] for d in report.dropped.values())
    assert report.tensors + dropped == len(src)
    assert {k for k, d in report.dropped.items() if d["why"].startswith("training-only")} == {
        "state_projector_choice", "action_projector_choice", "score_projector_choice"}
    assert report.dropped["vlm.lm_head"]["why"].startswith("tied")  # tiny ties its embedding
    assert set(report.mapped) == {"vlm.model.language_model", "vlm.model.visual", "dit.layers", "sink",
                                  "state_projector", "action_projector", "action_output_layer",
                                  "t_embedder", "t_projector"}
    got = _weights(out)
    # the converted tensors are the release's, bit for bit (bf16 in, bf16 out)
    for ours, theirs in (("action_expert.layers.1.attn.qkv_proj.bias", "model.dit.layers.1.attn.qkv_proj.bias"),
                         ("action_expert.sink.weight", "model.sink.weight"),
                         ("model.language_model.layers.3.mlp.up_proj.weight",
                          "model.vlm.model.language_model.layers.3.mlp.up_proj.weight")):
        assert torch.equal(got[ours], src[theirs])


def test_dimensions_come_from_the_tensors(release):
    _, _, model, _, out, _ = release
    cfg = load_checkpoint(out)[0].cfg
    assert (cfg.num_layers, cfg.dit_layers) == (4, 2)  # a VLM deeper than the DiT
    assert (cfg.dit.hidden_size, cfg.dit.num_attention_heads, cfg.dit.intermediate_size) == (32, 2, 128)
    assert (cfg.state_dim, cfg.action_dim, cfg.dtype, cfg.state_norm) == (60, 60, "bfloat16", "release")
    assert cfg.flow_prediction == "velocity"  # the release's DiT predicts the velocity
    assert cfg.choice.num_candidates == 0
    # the robot table's layout: grippers as deltas, unused slots masked
    kinds = {e.name: (e.kind, e.masked) for e in cfg.action_layout}
    assert kinds["left_gripper"] == ("gripper_delta", False) and kinds["unused_20_60"] == ("unused", True)


def test_config_py_was_parsed_not_run_and_stats_kept(release):
    root, _, _, st, out, _ = release
    assert not (root / MARKER).exists()
    _, norm, _ = load_checkpoint(out)
    np.testing.assert_allclose(norm.action_mean, st["mean"], atol=1e-6)
    np.testing.assert_allclose(norm.state_q99, st["q99"][0], atol=1e-6)
    # the release's state rule: clipped to [-1, 1], 0 where q99 <= q01 (slots 16..59)
    s = norm.normalise_state(np.full(60, 5.0, np.float32))
    assert np.all(s[:16] == 1.0) and np.all(s[16:] == 0.0)


def test_converted_checkpoint_is_served(release):
    _, _, _, _, out, _ = release
    policy = Policy.from_checkpoint(out, dtype="float32")
    obs = make_obs(policy.cfg, 3)
    a = policy.infer(obs, "put the red cube in the bin", seed=0).actions
    assert a.shape == (30, 60) and np.all(np.isfinite(a))
    assert np.all(a[:, 20:] == 0) and np.all(a[:, 7] == 0)  # masked slots carry nothing
    b = policy.infer(obs, "put the red cube in the bin", seed=1).actions
    assert not np.allclose(a[:, :7], b[:, :7])  # noise 1: a sample of the flow, not one chunk


def _fails(args, capsys, *needles):
    assert main(args) == 2
    err = capsys.readouterr().err
    for n in needles:
        assert n in err, err
    assert len(err.strip().splitlines()) == 1, err  # one line


def test_bad_sources_are_one_line_errors_and_leave_nothing(release, tmp_path, capsys):
    root, run, _, _, _, _ = release
    vc = ["--vlm-config", str(root / "vlm_config.json")]
    pt = run / "last.ckpt/checkpoint/mp_rank_00_model_states.pt"

    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(pt.read_bytes()[: pt.stat().st_size // 2])
    _fails(["convert", str(trunc), "--out", str(tmp_path / "o1"), "--tokenizer", str(run), *vc],
           capsys, "trunc.pt", "truncated or corrupt")

    class Payload:  # a pickle that names code
        def __reduce__(self):
            return (print, ("pwned",))

    evil = tmp_path / "evil.pt"
    torch.save({"module": {"model.sink.weight": Payload()}}, evil)  # torch's own container
    _fails(["convert", str(evil), "--out", str(tmp_path / "o2"), "--tokenizer", str(run), *vc],
           capsys, "evil.pt", "refused")

    nontensor = tmp_path / "nontensor.pt"
    torch.save({"module": {"model.sink.weight": [1.0, 2.0]}}, nontensor)
    _fails(["convert", str(nontensor), "--out", str(tmp_path / "o3"), "--tokenizer", str(run), *vc],
           capsys, "nontensor.pt", "not a tensor")
    legacy = tmp_path / "legacy.pt"  # not torch's zip container at all
    legacy.write_bytes(pickle.dumps({"module": {}}))
    _fails(["convert", str(legacy), "--out", str(tmp_path / "o4"), "--tokenizer", str(run), *vc],
           capsys, "legacy.pt", "corrupt")
    for o in ("o1", "o2", "o3", "o4"):
        assert not (tmp_path / o).exists()
    assert not any(p.name.startswith(".o") for p in tmp_path.iterdir())


def _run_copy(run: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(run, dst)
    return dst


def test_bad_config_py_and_stats(release, tmp_path, capsys):
    root, run, _, _, _, _ = release
    vc = ["--vlm-config", str(root / "vlm_config.json")]
    r1 = _run_copy(run, tmp_path / "r1")
    text = (r1 / "config.py").read_text()
    (r1 / "config.py").write_text(text.replace("mean=mean", "mean=compute_mean()"))
    _fails(["convert", str(r1), "--out", str(tmp_path / "o1"), *vc], capsys, "config.py", "not a literal")
    r2 = _run_copy(run, tmp_path / "r2")
    (r2 / "config.py").write_text(text.replace("mean=mean", f"mean={[[0.0] * 60] * 29}"))
    _fails(["convert", str(r2), "--out", str(tmp_path / "o2"), *vc], capsys, "config.py",
           "has shape (29, 60)")
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()
    assert not (root / MARKER).exists()


def test_dims_that_disagree_with_the_robot_layout(release, tmp_path, capsys):
    root, run, _, _, _, _ = release
    robot = Path(__file__).resolve().parents[2] / "config/robots/xr1_bimanual/robot.yaml"
    _fails(["convert", str(run), "--out", str(tmp_path / "o"), "--robot", str(robot),
            "--vlm-config", str(root / "vlm_config.json")], capsys, "60 dims", "robot layout covers 19")
    assert not (tmp_path / "o").exists()


def test_a_bare_hub_file_converts_without_stats_and_says_so_when_served(release, tmp_path):
    root, run, _, _, _, _ = release
    bare = tmp_path / "hub"
    bare.mkdir()
    (bare / "model_states.pt").write_bytes(
        (run / "last.ckpt/checkpoint/mp_rank_00_model_states.pt").read_bytes())
    with pytest.raises(ConvertError, match="tokenizer.json"):
        convert(bare, tmp_path / "o0", vlm_config=root / "vlm_config.json")
    out = convert(bare, tmp_path / "o", vlm_config=root / "vlm_config.json", tokenizer=run).out
    assert not (out / "norm_stats.safetensors").exists()
    with pytest.raises(CheckpointError, match="without action statistics"):
        load_checkpoint(out)
