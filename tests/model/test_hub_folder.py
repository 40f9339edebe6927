"""The converter on a synthetic hub folder (tests/model/hub_fixture.py): the release as
`hf download` leaves it, read as data, nothing from the folder run."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from xr1_policy_node.model.__main__ import main
from xr1_policy_node.model.checkpoint import converted_for, load_checkpoint
from xr1_policy_node.model.convert import convert
from xr1_policy_node.model.policy import Policy

from .conftest import make_obs
from .hub_fixture import MARKER, ROBOT_TYPES, make_hub_folder

torch.set_num_threads(1)
INSTRUCTION = "put the red cube in the bin"


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    root = tmp_path_factory.mktemp("hub")
    folder, model, st = make_hub_folder(root / "Xiaomi-Robotics-1")
    out = root / "converted"
    assert main(["convert", str(folder), "--robot-type", ROBOT_TYPES[0], "--out", str(out)]) == 0
    return root, folder, model, st, out


def _tensors(folder: Path) -> dict[str, torch.Tensor]:
    out = {}
    for f in sorted(folder.glob("model*.safetensors")):
        out.update(load_file(str(f)))
    return out


def test_converted_tensors_are_the_folders_bit_for_bit(hub):
    _, folder, _, _, out = hub
    src = _tensors(folder)
    with safe_open(str(out / "model.safetensors"), "pt") as f:
        for ours, theirs in (("action_expert.layers.1.attn.qkv_proj.bias", "dit.layers.1.attn.qkv_proj.bias"),
                             ("action_expert.t_projector.layers.0.weight", "t_projector.layers.0.weight"),
                             ("model.visual.blocks.0.mlp.linear_fc1.weight",
                              "vlm.model.visual.blocks.0.mlp.linear_fc1.weight")):
            assert torch.equal(f.get_tensor(ours), src[theirs])
    cfg = load_checkpoint(out)[0].cfg
    assert (cfg.num_layers, cfg.dit_layers, cfg.dit.hidden_size, cfg.dtype) == (4, 2, 32, "bfloat16")
    # the release's numerics: integrate in the weights' dtype, divide by std + 1e-6
    assert (cfg.flow_dtype, cfg.action_norm, cfg.state_norm) == ("model", "release", "release")


def test_the_chosen_robot_types_stats_and_the_source_are_recorded(hub, capsys):
    _, folder, _, st, out = hub
    _, norm, _ = load_checkpoint(out)
    want, other = st[ROBOT_TYPES[0]], st[ROBOT_TYPES[1]]
    np.testing.assert_allclose(norm.action_std, want["std"], atol=1e-6)
    assert not np.allclose(norm.action_std, other["std"], atol=1e-4)
    np.testing.assert_allclose(norm.state_q99, want["q99"][0])
    assert main(["info", str(out)]) == 0
    info = json.loads(capsys.readouterr().out)
    src = info["source"]
    assert src["kind"] == "hub_folder" and src["robot_type"] == ROBOT_TYPES[0]
    assert src["stats"] == f"processor_config.json:norm_stats.{ROBOT_TYPES[0]}"
    shards = sorted(p.name for p in folder.glob("model-*.safetensors"))
    assert set(shards) | {"config.json", "model.safetensors.index.json", "processor_config.json",
                          "tokenizer.json"} <= set(src["files"])
    for name, digest in src["files"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name
    assert not any(n.endswith(".py") for n in src["files"])  # the code files are not even read
    # the node names the robot table the layout came from when served with another
    assert converted_for(out) == "config/robots/xr1_bimanual/release_layout.yaml"


def test_served_and_nothing_from_the_folder_ran(hub):
    root, folder, _, _, out = hub
    policy = Policy.from_checkpoint(out)  # bf16, as converted
    obs = make_obs(policy.cfg, 3)
    a = policy.infer(obs, INSTRUCTION, seed=0).actions
    assert a.shape == (30, 60) and np.all(np.isfinite(a))
    assert np.all(a[:, 20:] == 0)  # the robot table's unused slots carry nothing
    prefix = policy.infer(obs, INSTRUCTION, prefix=a[:4], seed=1).actions
    np.testing.assert_array_equal(prefix[:4], a[:4])  # the committed prefix comes back as given
    assert not (root / MARKER).exists() and not (folder / MARKER).exists()


def test_the_flow_accumulates_in_the_weights_dtype_as_the_release(hub):
    _, _, _, _, out = hub
    model, norm, tok = load_checkpoint(out)
    from xr1_policy_node.model.prompt import Preprocessor

    obs = make_obs(model.cfg, 4)
    pre = Preprocessor(model.cfg, tok)
    inputs = pre.batch([(obs.images, INSTRUCTION)])
    s = torch.from_numpy(norm.normalise_state(obs.state))[None]
    noise = torch.randn(1, 30, 60, generator=torch.Generator().manual_seed(0))
    release, _ = model.sample(inputs, s, noise)
    model.cfg = model.cfg.replace(flow_dtype="float32")
    ours, _ = model.sample(inputs, s, noise)
    # bf16 steps leave bf16 values; float32 steps do not, and the two differ
    assert torch.equal(release.to(torch.bfloat16).float(), release)
    assert not torch.equal(ours.to(torch.bfloat16).float(), ours)
    assert 0 < (release - ours).abs().max() < 0.5


def test_the_release_prefix_rule_divides_by_std_plus_eps():
    from xr1_policy_node.model.norm import NormStats

    std = np.array([[0.5, 0.0]], np.float32)
    ours = NormStats(np.zeros(1), np.ones(1), np.zeros((1, 2)), std)
    theirs = NormStats(np.zeros(1), np.ones(1), np.zeros((1, 2)), std, release_actions=True)
    a = np.array([[1.0, 2e-6]], np.float32)
    np.testing.assert_allclose(theirs.normalise_actions(a), [[1.0 / (0.5 + 1e-6), 2.0]], rtol=1e-5)
    np.testing.assert_allclose(ours.normalise_actions(a), [[2.0, 0.0]])  # floored, and 0 where still
    for n in (ours, theirs):
        np.testing.assert_allclose(n.denormalise_actions(n.normalise_actions(a[:, :1].repeat(2, 1)))[:, 0],
                                   a[:, 0], rtol=1e-6)


def test_both_spellings_of_the_names_convert_alike(hub, tmp_path):
    _, _, _, _, out = hub
    folder, _, _ = make_hub_folder(tmp_path / "prefixed", prefixed=True, shards=2, marker_dir=tmp_path)
    o = convert(folder, tmp_path / "o", robot_type=ROBOT_TYPES[0]).out
    a, b = load_file(str(out / "model.safetensors")), load_file(str(o / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _fails(args, capsys, *needles):
    assert main(args) == 2
    err = capsys.readouterr().err
    for n in needles:
        assert n in err, err
    assert len(err.strip().splitlines()) == 1, err  # one line
    return err


def _left_nothing(parent: Path, out: str) -> None:
    assert not (parent / out).exists()
    assert not [p for p in parent.iterdir() if p.name.startswith(f".{out}.partial")]


def test_robot_type_choice_is_explicit(hub, tmp_path, capsys):
    _, folder, _, _, _ = hub
    _fails(["convert", str(folder), "--out", str(tmp_path / "o1")], capsys,
           "processor_config.json", "2 robot types", *ROBOT_TYPES, "--robot-type")
    _fails(["convert", str(folder), "--robot-type", "humanoid", "--out", str(tmp_path / "o2")], capsys,
           "humanoid", *ROBOT_TYPES)
    for o in ("o1", "o2"):
        _left_nothing(tmp_path, o)


def test_stats_from_a_file_where_the_folder_has_none(hub, tmp_path, capsys):
    _, folder, _, st, _ = hub
    bare = tmp_path / "bare"
    shutil.copytree(folder, bare)
    (bare / "processor_config.json").write_text(json.dumps({"processor_class": "XR1Processor"}))
    # no stats anywhere: converts (the hub's base model has none), and says so when served
    assert convert(bare, tmp_path / "o0").robot_type is None
    assert not (tmp_path / "o0/norm_stats.safetensors").exists()
    _fails(["convert", str(bare), "--robot-type", "xr1_bimanual", "--out", str(tmp_path / "o1")],
           capsys, "none of processor_config.json", "--stats")
    entry = {k: v.tolist() for k, v in st[ROBOT_TYPES[1]].items()}
    (tmp_path / "one.yaml").write_text(yaml.safe_dump({"data": {"params": {"train_datasets": entry}}}))
    r = convert(bare, tmp_path / "o2", stats=tmp_path / "one.yaml", robot_type="my_robot")
    assert r.robot_type == "my_robot" and r.stats_from == "one.yaml:data.params.train_datasets"
    np.testing.assert_allclose(load_checkpoint(r.out)[1].action_mean, st[ROBOT_TYPES[1]]["mean"], atol=1e-6)
    (tmp_path / "table.json").write_text(json.dumps({"a": entry, "b": entry}))
    _fails(["convert", str(bare), "--stats", str(tmp_path / "table.json"), "--out", str(tmp_path / "o3")],
           capsys, "table.json", "['a', 'b']")
    bad = dict(entry, std=entry["std"][:29])
    (tmp_path / "short.json").write_text(json.dumps(bad))
    _fails(["convert", str(bare), "--stats", str(tmp_path / "short.json"), "--out", str(tmp_path / "o4")],
           capsys, "short.json", "std has shape (29, 60)")
    for o in ("o1", "o3", "o4"):
        _left_nothing(tmp_path, o)


def _copy(folder: Path, dst: Path) -> Path:
    shutil.copytree(folder, dst)
    return dst


def _index(folder: Path) -> dict:
    return json.loads((folder / "model.safetensors.index.json").read_text())


def _rewrite_shard_of(folder: Path, key: str, change) -> Path:
    """Rewrite the shard holding `key` with change(tensors) applied; returns the shard."""
    index = _index(folder)
    shard = folder / index["weight_map"][key]
    tensors = load_file(str(shard))
    change(tensors)
    save_file(tensors, str(shard))
    index["weight_map"] = {**{k: v for k, v in index["weight_map"].items() if k in tensors or v != shard.name},
                           **dict.fromkeys(tensors, shard.name)}
    (folder / "model.safetensors.index.json").write_text(json.dumps(index))
    return shard


def test_bad_folders_are_one_line_errors_naming_file_and_key(hub, tmp_path, capsys):
    _, folder, _, _, _ = hub
    rt = ["--robot-type", ROBOT_TYPES[0]]
    key = "dit.layers.0.mlp.up_proj.weight"

    f1 = _copy(folder, tmp_path / "missing_shard")
    shard = f1 / _index(f1)["weight_map"][key]
    shard.unlink()
    _fails(["convert", str(f1), *rt, "--out", str(tmp_path / "o1")], capsys,
           "model.safetensors.index.json", shard.name, "missing")

    f2 = _copy(folder, tmp_path / "truncated")
    shard = f2 / _index(f2)["weight_map"][key]
    shard.write_bytes(shard.read_bytes()[:-1000])
    _fails(["convert", str(f2), *rt, "--out", str(tmp_path / "o2")], capsys, shard.name, "truncated",
           "tensor ")

    f3 = _copy(folder, tmp_path / "wrong_shape")
    shard = _rewrite_shard_of(f3, key, lambda t: t.__setitem__(key, t[key][:-1].clone()))
    _fails(["convert", str(f3), *rt, "--out", str(tmp_path / "o3")], capsys, shard.name, key, "shape")

    f4 = _copy(folder, tmp_path / "unknown_key")
    shard = _rewrite_shard_of(f4, key, lambda t: t.__setitem__("vision_tower.extra.weight",
                                                                 torch.zeros(2, dtype=torch.bfloat16)))
    _fails(["convert", str(f4), *rt, "--out", str(tmp_path / "o4")], capsys, shard.name,
           "vision_tower.extra.weight", "unmapped")

    f5 = _copy(folder, tmp_path / "int_dtype")
    shard = _rewrite_shard_of(f5, key, lambda t: t.__setitem__(key, t[key].to(torch.int32)))
    _fails(["convert", str(f5), *rt, "--out", str(tmp_path / "o5")], capsys, shard.name, key,
           "expected floating point")

    f6 = _copy(folder, tmp_path / "huge_header")  # claims a terabyte of header: refused unread
    shard = f6 / _index(f6)["weight_map"][key]
    data = shard.read_bytes()
    shard.write_bytes((2**40).to_bytes(8, "little") + data[8:])
    _fails(["convert", str(f6), *rt, "--out", str(tmp_path / "o6")], capsys, shard.name,
           "header claims 1099511627776 bytes")

    f7 = _copy(folder, tmp_path / "qwen3_vl")  # another architecture's config.json
    (f7 / "config.json").write_text(json.dumps({"model_type": "qwen3_vl",
                                                "architectures": ["Qwen3VLForConditionalGeneration"]}))
    _fails(["convert", str(f7), *rt, "--out", str(tmp_path / "o7")], capsys, "config.json", "qwen3_vl",
           "not a Xiaomi-Robotics-1 model folder", "auto_map")
    for i in range(1, 8):
        _left_nothing(tmp_path, f"o{i}")
    assert not (tmp_path / MARKER).exists()
