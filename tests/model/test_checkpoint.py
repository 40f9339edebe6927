"""Checkpoint round trips and clear failures (file and tensor named), never unpickling."""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from xr1_policy_node.model import CheckpointError, NormStats, Policy, init_checkpoint
from xr1_policy_node.model.checkpoint import load_checkpoint, save_checkpoint
from xr1_policy_node.model.modeling import XR1Model

from .conftest import make_model, make_obs


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory, cfg):
    return init_checkpoint(cfg, seed=7, out=tmp_path_factory.mktemp("ckpt"))


def _copy(ckpt, tmp_path):
    dst = tmp_path / "c"
    shutil.copytree(ckpt, dst)
    return dst


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_layout_of_the_directory(ckpt, cfg):
    names = sorted(p.name for p in ckpt.iterdir())
    assert names == ["config.json", "model.safetensors", "norm_stats.safetensors",
                     "tokenizer.json", "tokenizer_config.json"]
    doc = json.loads((ckpt / "config.json").read_text())
    table = doc["config"]["action_layout"]
    assert table[0] == {"name": "left_ee_pos", "start": 0, "stop": 3, "kind": "ee_delta_pos",
                        "masked": False}
    assert sum(e["stop"] - e["start"] for e in table) == cfg.action_dim == 19


def test_round_trip_is_bit_exact(tmp_path, cfg):
    model = make_model(cfg, seed=3)  # non-trivial adaLN weights
    rng = np.random.default_rng(0)
    norm = NormStats(rng.uniform(-2, -1, cfg.state_dim), rng.uniform(1, 2, cfg.state_dim),
                     rng.normal(size=(cfg.chunk_size, cfg.action_dim)),
                     rng.uniform(0.1, 2, (cfg.chunk_size, cfg.action_dim)))
    from xr1_policy_node.model.prompt import load_tokenizer
    save_checkpoint(tmp_path, model, norm, load_tokenizer())
    loaded, norm2, tok = load_checkpoint(tmp_path)
    assert loaded.cfg == cfg
    sd0, sd1 = model.state_dict(), loaded.state_dict()
    assert sd0.keys() == sd1.keys()
    for k in sd0:
        assert torch.equal(sd0[k], sd1[k]), k
    assert loaded.tied
    for name in NormStats.TENSORS:
        assert np.array_equal(getattr(norm, name), getattr(norm2, name))
    assert tok.convert_tokens_to_ids("<|image_pad|>") == 151655
    # and the same actions from the same noise
    obs = make_obs(cfg, 0)
    a = Policy(model, norm, __import__("xr1_policy_node.model.prompt", fromlist=["x"]).Preprocessor(
        cfg, tok)).infer(obs, "pick", seed=1).actions
    b = Policy.from_checkpoint(tmp_path).infer(obs, "pick", seed=1).actions
    assert np.array_equal(a, b)


def test_init_is_deterministic_in_the_seed(ckpt, tmp_path, cfg):
    again = init_checkpoint(cfg, seed=7, out=tmp_path / "again")
    other = init_checkpoint(cfg, seed=8, out=tmp_path / "other")
    for name in ("model.safetensors", "norm_stats.safetensors", "config.json", "tokenizer.json"):
        assert _sha(ckpt / name) == _sha(again / name), name
    assert _sha(ckpt / "model.safetensors") != _sha(other / "model.safetensors")


def test_sharded_round_trip(tmp_path, cfg, ckpt):
    model, norm, tok = load_checkpoint(ckpt)
    save_checkpoint(tmp_path, model, norm, tok, max_shard_bytes=8 * 1024**2)
    shards = sorted(p.name for p in tmp_path.glob("model-*.safetensors"))
    assert len(shards) >= 3 and not (tmp_path / "model.safetensors").exists()
    index = json.loads((tmp_path / "model.safetensors.index.json").read_text())
    assert set(index["weight_map"].values()) == set(shards)
    again, _, _ = load_checkpoint(tmp_path)
    for k, v in model.state_dict().items():
        assert torch.equal(v, again.state_dict()[k]), k
    # a shard gone: the error names it
    (tmp_path / shards[1]).unlink()
    with pytest.raises(CheckpointError, match=shards[1]):
        load_checkpoint(tmp_path)


def test_missing_files_are_named(ckpt, tmp_path):
    for name in ("config.json", "model.safetensors", "norm_stats.safetensors", "tokenizer.json"):
        d = _copy(ckpt, tmp_path / name)
        (d / name).unlink()
        with pytest.raises(CheckpointError, match=f"{name}: missing"):
            load_checkpoint(d)
    with pytest.raises(CheckpointError, match="not a checkpoint directory"):
        load_checkpoint(tmp_path / "nowhere")


def test_truncated_weights_fail_clearly(ckpt, tmp_path):
    d = _copy(ckpt, tmp_path)
    path = d / "model.safetensors"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"model\.safetensors: unreadable or truncated"):
        load_checkpoint(d)
    path.write_bytes(data[:5])
    with pytest.raises(CheckpointError, match=r"model\.safetensors"):
        load_checkpoint(d)


def test_shape_mismatch_names_file_and_tensor(ckpt, tmp_path):
    d = _copy(ckpt, tmp_path)
    sd = load_file(str(d / "model.safetensors"))
    key = "action_expert.layers.2.attn.qkv_proj.weight"
    sd[key] = sd[key][:, :-1].contiguous()
    save_file(sd, str(d / "model.safetensors"))
    with pytest.raises(CheckpointError, match=rf"model\.safetensors: tensor {key} has shape \(96, 31\)"):
        load_checkpoint(d)


def test_missing_and_unexpected_tensors(ckpt, tmp_path):
    d = _copy(ckpt, tmp_path)
    sd = load_file(str(d / "model.safetensors"))
    sd.pop("choice_head.score_out.bias")
    save_file(sd, str(d / "model.safetensors"))
    with pytest.raises(CheckpointError, match=r"1 tensors missing: choice_head\.score_out\.bias"):
        load_checkpoint(d)
    sd["choice_head.score_out.bias"] = torch.zeros(1)
    sd["extra.weight"] = torch.zeros(3)
    save_file(sd, str(d / "model.safetensors"))
    with pytest.raises(CheckpointError, match=r"unexpected tensor extra\.weight"):
        load_checkpoint(d)


def test_config_mismatch_with_weights(ckpt, tmp_path):
    """A config that disagrees with the tensors (wider DiT) fails on the first tensor."""
    d = _copy(ckpt, tmp_path)
    doc = json.loads((d / "config.json").read_text())
    doc["config"]["dit"].update(hidden_size=64, num_attention_heads=4)
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"model\.safetensors: tensor action_expert\.\S+ has shape"):
        load_checkpoint(d)


def test_bad_config_json(ckpt, tmp_path):
    d = _copy(ckpt, tmp_path)
    (d / "config.json").write_text("{not json")
    with pytest.raises(CheckpointError, match=r"config\.json: not valid JSON"):
        load_checkpoint(d)
    doc = json.loads((ckpt / "config.json").read_text())
    doc["config"]["chunk_sise"] = 30
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"config\.json: config: unknown keys \['chunk_sise'\]"):
        load_checkpoint(d)
    doc = json.loads((ckpt / "config.json").read_text())
    doc["config"]["chunk_size"] = "30"
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"chunk_size: expected int"):
        load_checkpoint(d)
    doc = json.loads((ckpt / "config.json").read_text())
    doc["format"] = "something-else"
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="not an xr1-policy config"):
        load_checkpoint(d)


def test_format_1_the_earlier_dit_is_refused_with_what_to_do(ckpt, tmp_path):
    """xr1's earlier DiT is gone (one DiT, the release's): its checkpoints say so, not a shape error."""
    d = _copy(ckpt, tmp_path)
    doc = json.loads((ckpt / "config.json").read_text())
    doc["format_version"] = 1
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"config\.json: format_version 1 \(xr1's earlier DiT, "
                                              r"no longer served: retrain"):
        load_checkpoint(d)
    doc["format_version"] = 3
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"format_version 3, expected 2"):
        load_checkpoint(d)
    # format 2 written while both DiTs existed carries dit.cond_dim 0 (the release's): still loads
    doc = json.loads((ckpt / "config.json").read_text())
    doc["config"]["dit"]["cond_dim"] = 0
    (d / "config.json").write_text(json.dumps(doc))
    assert load_checkpoint(d)[0].cfg == load_checkpoint(ckpt)[0].cfg
    doc["config"]["dit"]["cond_dim"] = 32
    (d / "config.json").write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"config\.dit: unknown keys \['cond_dim'\]"):
        load_checkpoint(d)


def test_norm_stats_mismatch(ckpt, tmp_path, cfg):
    d = _copy(ckpt, tmp_path)
    stats = load_file(str(d / "norm_stats.safetensors"))
    stats["action_std"] = torch.ones(cfg.chunk_size, cfg.action_dim - 1)
    save_file(stats, str(d / "norm_stats.safetensors"))
    with pytest.raises(CheckpointError, match=r"norm_stats\.safetensors.*action_std"):
        load_checkpoint(d)
    stats["action_std"] = torch.ones(cfg.chunk_size, cfg.action_dim)
    stats.pop("state_q99")
    save_file(stats, str(d / "norm_stats.safetensors"))
    with pytest.raises(CheckpointError, match=r"norm_stats\.safetensors: tensor state_q99 missing"):
        load_checkpoint(d)


class _Boom:
    def __reduce__(self):
        return (open, ("/tmp/xr1_unpickled_marker", "w"))


def test_pickle_is_never_loaded(ckpt, tmp_path):
    marker = __import__("pathlib").Path("/tmp/xr1_unpickled_marker")
    marker.unlink(missing_ok=True)
    d = _copy(ckpt, tmp_path)
    (d / "model.safetensors").write_bytes(pickle.dumps(_Boom()))
    with pytest.raises(CheckpointError, match=r"model\.safetensors"):
        load_checkpoint(d)
    d2 = _copy(ckpt, tmp_path / "t")
    torch.save({"x": _Boom()}, d2 / "model.safetensors")
    with pytest.raises(CheckpointError, match=r"model\.safetensors"):
        load_checkpoint(d2)
    assert not marker.exists()


def test_loaded_model_is_a_plain_model(ckpt):
    model, _, _ = load_checkpoint(ckpt)
    assert isinstance(model, XR1Model) and not model.training
