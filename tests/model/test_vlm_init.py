"""`init --vlm-from`: a policy whose VLM is a Hugging Face Qwen3-VL folder, bit for bit."""

from __future__ import annotations

import shutil

import torch
from safetensors import safe_open
from transformers import Qwen3VLConfig, Qwen3VLForConditionalGeneration

from xr1_policy_node.model.__main__ import main
from xr1_policy_node.model.checkpoint import load_checkpoint
from xr1_policy_node.model.presets import tiny
from xr1_policy_node.model.prompt import bundled_tokenizer_file

torch.set_num_threads(1)


def test_vlm_tensors_are_bit_equal(tmp_path, capsys):
    torch.manual_seed(0)
    hf = Qwen3VLForConditionalGeneration(Qwen3VLConfig(**tiny().vlm))
    folder = tmp_path / "qwen3vl"
    hf.save_pretrained(folder)
    shutil.copy(bundled_tokenizer_file(), folder / "tokenizer.json")
    out = tmp_path / "policy"
    assert main(["init", "--vlm-from", str(folder), "--preset", "tiny", "--out", str(out)]) == 0
    model, _, _ = load_checkpoint(out)
    theirs = hf.state_dict()
    ours = model.state_dict()
    vlm_keys = [k for k in theirs if k.startswith("model.")]
    assert len(vlm_keys) > 50
    for k in vlm_keys:
        assert torch.equal(ours[k], theirs[k]), k
    assert model.cfg.vlm["text_config"]["num_hidden_layers"] == 4
    assert model.cfg.dit_layers == 4  # the DiT takes the VLM's depth, the preset's width
    with safe_open(str(folder / "model.safetensors"), "pt") as f:
        assert set(f.keys()) <= set(ours) | {"lm_head.weight"}  # noqa: SIM118 - safe_open API


def test_a_folder_that_is_not_qwen3_vl(tmp_path, capsys):
    (tmp_path / "config.json").write_text('{"model_type": "llama"}')
    assert main(["init", "--vlm-from", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "qwen3_vl" in capsys.readouterr().err
