"""Co-training on questions about the views: the answer tokens are the only labels, and the
loss reaches the vision tower."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from xr1_policy_node.model import NormStats
from xr1_policy_node.model.config import ConfigError
from xr1_policy_node.model.train import TrainBatch, Trainer

from .conftest import make_model, make_obs


def test_question_batch_labels_only_the_answer(pre, cfg, tokenizer):
    obs = [make_obs(cfg, seed=k, size=(64, 64)) for k in range(2)]
    inputs, labels = pre.question_batch([
        (obs[0].images, "Which cube does the left wrist camera see?", "the red cube"),
        (obs[1].images, "Which cube does the right wrist camera see?", "no cube")])
    assert labels.shape == inputs.input_ids.shape
    for row, want in zip(labels, ["the red cube", "no cube"], strict=True):
        kept = row[row != -100].tolist()
        assert tokenizer.decode(kept) == want + "<|im_end|>"
    # the shorter row is left padded, and padding is never a label
    assert (labels[inputs.attention_mask == 0] == -100).all()
    # the question sees the same views as the action prompt: one image block per camera
    assert inputs.image_grid_thw.shape[0] == 2 * len(cfg.cameras)
    with pytest.raises(ValueError, match="must not be empty"):
        pre.question_batch([(obs[0].images, "Which?", " ")])


def test_view_qa_loss_joins_the_total_and_trains_the_vision_tower(pre, cfg):
    qa_cfg = cfg.replace(view_qa_weight=0.5)
    model = make_model(qa_cfg, seed=0).train()
    norm = NormStats.identity(qa_cfg.state_dim, qa_cfg.chunk_size, qa_cfg.action_dim)
    trainer = Trainer(model, pre, norm, seed=0)
    obs = [make_obs(qa_cfg, seed=k, size=(64, 64)) for k in range(2)]
    acts = np.zeros((2, qa_cfg.chunk_size, qa_cfg.action_dim), np.float32)
    questions = [("Which cube does the left wrist camera see?", "the green cube")] * 2
    losses = trainer.losses(TrainBatch(obs, ["pick up the cube"] * 2, acts, questions=questions))
    assert math.isfinite(losses["view_qa"].item()) and losses["view_qa"].item() > 1
    without = {k: v for k, v in losses.items() if k not in ("total", "view_qa")}
    rest = trainer.losses(TrainBatch(obs, ["pick up the cube"] * 2, acts))  # no questions
    assert "view_qa" not in rest
    assert set(without) == set(rest) - {"total"}
    model.zero_grad()
    (0.5 * losses["view_qa"]).backward()
    vision = [p.grad for p in model.model.visual.parameters() if p.grad is not None]
    assert vision and any(float(g.abs().sum()) > 0 for g in vision)
    with pytest.raises(ValueError, match="questions"):
        trainer.losses(TrainBatch(obs, ["pick up the cube"] * 2, acts, questions=questions[:1]))


def test_view_qa_weight_must_be_finite_and_not_negative(cfg):
    for bad in (-0.1, float("nan")):
        with pytest.raises(ConfigError, match="view_qa_weight"):
            cfg.replace(view_qa_weight=bad)
    assert cfg.view_qa_weight == 0.0  # off unless asked for: the release has no such term
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ConfigError, match="view_qa_where"):
            cfg.replace(view_qa_where=bad)


def test_a_closed_answer_set_scores_among_its_own_tokens(pre, cfg):
    from xr1_policy_node.data.view_questions import ANSWERS

    qa_cfg = cfg.replace(view_qa_weight=1.0)
    model = make_model(qa_cfg, seed=0)
    norm = NormStats.identity(qa_cfg.state_dim, qa_cfg.chunk_size, qa_cfg.action_dim)
    trainer = Trainer(model, pre, norm, seed=0)
    obs = [make_obs(qa_cfg, seed=k, size=(64, 64)) for k in range(2)]
    acts = np.zeros((2, qa_cfg.chunk_size, qa_cfg.action_dim), np.float32)
    qa = [("Which cube does the left wrist camera see?", "the red cube"),
          ("Which cube does the right wrist camera see?", "no cube")]
    batch = TrainBatch(obs, ["pick up the cube"] * 2, acts, questions=qa)
    with torch.no_grad():
        whole = trainer._view_qa(batch).item()
        batch.answer_choices = ANSWERS
        closed = trainer._view_qa(batch).item()
    vocab = trainer._answer_vocab(ANSWERS)
    # untrained: about ln of the choices' token count, against ln(151936) = 11.9
    assert closed < math.log(len(vocab)) + 1.5 < whole
