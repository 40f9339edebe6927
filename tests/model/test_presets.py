"""Presets, parameter counts (meta device) and the `init` / `params` commands."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import pytest

from xr1_policy_node.model import DEFAULT_ACTION_LAYOUT, ConfigError, LayoutEntry, get_preset
from xr1_policy_node.model.__main__ import main
from xr1_policy_node.model.config import LayoutError, XR1Config
from xr1_policy_node.model.modeling import XR1Model


def _run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "xr1_policy_node.model", *args], capture_output=True,
                          text=True, timeout=timeout, check=False, env=env)


@pytest.fixture(scope="module")
def counts():
    proc = _run("params")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_params_command_prints_every_preset(counts):
    assert set(counts) == {"tiny", "xr1-2b", "xr1-5b", "xr1-10b"}
    for c in counts.values():
        assert c["total"] == c["vlm"] + c["dit"] + c["choice_head"]
        assert c["vlm"] == c["vlm_vision"] + c["vlm_text"]


def test_dit_sizes_match_the_paper(counts):
    # The paper's figures are the layer stacks (16 d^2 per layer); the release's projectors,
    # timestep embedder and sink add about 10 d^2 (1.7 % at 5B).
    assert abs(counts["xr1-2b"]["dit_layers"] / 470e6 - 1) < 0.01
    assert abs(counts["xr1-5b"]["dit_layers"] / 604e6 - 1) < 0.01
    assert 0 < counts["xr1-5b"]["dit"] - counts["xr1-5b"]["dit_layers"] < 11 * 1024**2
    # 10B: 16 d^2 per layer at d = 2048 gives 2.42 B, not the listed 1.5 B (presets.xr1_10b).
    assert abs(counts["xr1-10b"]["dit_layers"] / (36 * 16 * 2048**2) - 1) < 0.01


def test_vlm_sizes_match_qwen3_vl(counts):
    for name, want in (("xr1-2b", 2.1e9), ("xr1-5b", 4.4e9), ("xr1-10b", 8.8e9)):
        assert abs(counts[name]["vlm"] / want - 1) < 0.02, (name, counts[name]["vlm"])


@pytest.mark.parametrize("name", ["tiny", "xr1-2b", "xr1-5b", "xr1-10b"])
def test_dit_shares_layers_heads_with_the_vlm(name):
    import torch

    cfg = get_preset(name)
    with torch.device("meta"):
        model = XR1Model(cfg)
    text = model.model.config.text_config
    dit = model.action_expert
    assert len(dit.layers) == text.num_hidden_layers
    attn = dit.layers[0].attn
    assert attn.head_dim == text.head_dim and attn.heads % text.num_key_value_heads == 0
    assert dit.hidden_size == cfg.dit.hidden_size
    if name != "tiny":
        assert text.head_dim == 128 and text.num_key_value_heads == 8


def test_tiny_defaults():
    cfg = get_preset("tiny")
    assert (cfg.chunk_size, cfg.action_dim, cfg.state_dim) == (30, 19, 38)  # robot.yaml's S
    assert XR1Config.__dataclass_fields__["state_dim"].default == 32
    assert cfg.action_layout == DEFAULT_ACTION_LAYOUT
    assert (cfg.num_steps, cfg.step_dt) == (5, 0.2)
    assert cfg.cameras == ("ego", "left_wrist", "right_wrist")
    assert get_preset("xr1-5b").max_pixels == 160_000


def test_init_command_is_deterministic(tmp_path, capsys):
    proc = _run("init", "--preset", "tiny", "--seed", "5", "--out", str(tmp_path / "a"))
    assert proc.returncode == 0, proc.stderr
    assert main(["init", "--preset", "tiny", "--seed", "5", "--out", str(tmp_path / "b")]) == 0
    for name in ("model.safetensors", "config.json", "norm_stats.safetensors"):
        a, b = ((tmp_path / d / name).read_bytes() for d in "ab")
        assert hashlib.sha256(a).digest() == hashlib.sha256(b).digest(), name
    assert main(["init", "--preset", "tiny", "--seed", "5", "--out", str(tmp_path / "a")]) == 2
    assert "not empty" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["init", "--preset", "nope", "--seed", "5", "--out", str(tmp_path / "c")])
    assert "nope" in capsys.readouterr().err


def test_config_round_trip_and_validation():
    cfg = get_preset("xr1-5b")
    assert XR1Config.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    layout = list(DEFAULT_ACTION_LAYOUT)
    with pytest.raises(ConfigError, match="covered twice"):
        cfg.replace(action_layout=(*layout, LayoutEntry("dup", 2, 3, "joint_delta")))
    with pytest.raises(ConfigError, match=r"uncovered"):
        cfg.replace(action_layout=tuple(layout[:-1]))
    # an entry checks itself (kinematics' LayoutEntry, the codec's type); from a file it is a
    # ConfigError like every other bad value
    with pytest.raises(LayoutError, match="kind 'teleport' not in"):
        LayoutEntry("x", 0, 1, "teleport")
    with pytest.raises(LayoutError, match="2 wide, kind joint_delta needs 1"):
        LayoutEntry("x", 0, 2, "joint_delta")
    bad = cfg.to_dict()
    bad["action_layout"][0]["kind"] = "teleport"
    with pytest.raises(ConfigError, match=r"action_layout\[left_ee_pos\]: kind 'teleport' not in"):
        XR1Config.from_dict(bad)
    with pytest.raises(ConfigError, match="beyond action_dim"):
        cfg.replace(action_dim=18)
    with pytest.raises(ConfigError, match="step_dt"):
        cfg.replace(num_steps=6)
    with pytest.raises(ConfigError, match="inference_head"):
        cfg.replace(inference_head="beam")
    with pytest.raises(ConfigError, match="camera"):
        cfg.replace(cameras=("ego", "ceiling"))
    # a layout with another D is fine when action_dim agrees (the checkpoint carries it)
    wide = cfg.replace(action_dim=20, action_layout=(*layout, LayoutEntry("extra", 19, 20, "joint_abs")))
    assert wide.action_loss_mask == [True] * 20


def test_tiny_matches_the_robot_description():
    """The tiny preset's action layout and state size are those of config/robots/xr1_bimanual."""
    import yaml

    path = __import__("pathlib").Path(__file__).resolve().parents[2] / "config/robots/xr1_bimanual/robot.yaml"
    doc = yaml.safe_load(path.read_text())
    cfg = get_preset("tiny")
    table = [(e["name"], e["slice"][0], e["slice"][1], e["kind"], e["masked"])
             for e in doc["action_layout"]["entries"]]
    assert table == [(e.name, e.start, e.stop, e.kind, e.masked) for e in cfg.action_layout]
    state_dim = max(e["slice"][1] for e in doc["state_layout"]["entries"])
    assert cfg.state_dim == state_dim
