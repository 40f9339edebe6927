"""Questions about the wrist views, answered by the colour rule; a batch can carry them."""

from __future__ import annotations

import numpy as np
import pytest

from xr1_policy_node.data.view_questions import (
    ANSWERS,
    NOT_IN_VIEW,
    QUESTIONS,
    WHERE_ANSWERS,
    answer,
    colour_pixels,
    named_colour,
    target_question,
    view_question,
    view_questions,
    visible_cubes,
    where_answer,
    where_question,
)

TABLE = (230, 180, 140)  # the table's tan: red leads green by 50, under the margin
RED, GREEN = (217, 26, 26), (26, 191, 51)


def view(*cubes):
    im = np.full((16, 16, 3), TABLE, np.uint8)
    for k, rgb in enumerate(cubes):
        im[2 + 6 * k: 5 + 6 * k, 3:6] = rgb  # 9 pixels each
    return im


def test_colour_rule_counts_each_cube_and_not_the_table():
    assert colour_pixels(view(), "red") == 0 and colour_pixels(view(), "green") == 0
    assert colour_pixels(view(RED, GREEN), "red") == 9
    assert colour_pixels(view(RED, GREEN), "green") == 9
    assert visible_cubes(view(GREEN)) == ["green"]
    assert visible_cubes(view(GREEN, RED)) == ["red", "green"]
    assert visible_cubes(view(RED), min_pixels=10) == []


def test_answers_and_questions():
    assert answer([]) == "no cube"
    assert answer(["red"]) == "the red cube"
    assert answer(["red", "green"]) == "the red and the green cubes"
    images = {"ego": view(RED, GREEN), "left_wrist": view(GREEN), "right_wrist": view()}
    assert view_question(images, "left_wrist") == (QUESTIONS["left_wrist"], "the green cube")
    assert view_question(images, "right_wrist") == (QUESTIONS["right_wrist"], "no cube")
    qa = view_questions([images] * 50, np.random.default_rng(0))
    assert {q for q, _ in qa} == set(QUESTIONS.values())  # both wrists get asked about


def test_where_names_the_cell_of_the_colours_centroid():
    im = np.full((16, 16, 3), TABLE, np.uint8)
    assert where_answer(im, "red") == NOT_IN_VIEW
    im[0:3, 0:3] = RED  # top left
    im[12:15, 9:12] = GREEN  # centroid (13, 10) of 16: cell (6, 5) of 8
    assert where_answer(im, "red") == "row 1, column 1"
    assert where_answer(im, "green") == "row 7, column 6"
    images = {"ego": im, "left_wrist": view(), "right_wrist": view(GREEN)}
    assert where_question(images, "ego", "green") == (
        "Where does the ego camera see the green cube?", "row 7, column 6")
    assert where_question(images, "left_wrist", "red")[1] == NOT_IN_VIEW
    assert set(WHERE_ANSWERS) <= set(ANSWERS) and len(set(WHERE_ANSWERS)) == 65
    with pytest.raises(ValueError, match="no camera"):
        where_question(images, "back", "red")


def test_a_share_of_the_questions_asks_where():
    images = {"ego": view(RED, GREEN), "left_wrist": view(GREEN), "right_wrist": view()}
    which = view_questions([images] * 40, np.random.default_rng(0))
    assert view_questions([images] * 40, np.random.default_rng(0), where=0.0) == which
    assert all(q.startswith("Where") for q, _ in view_questions([images] * 40,
                                                                np.random.default_rng(1), 1.0))
    mixed = [q for q, _ in view_questions([images] * 200, np.random.default_rng(2), 0.5)]
    assert 60 < sum(q.startswith("Where") for q in mixed) < 140
    with pytest.raises(ValueError, match="probability"):
        view_questions([images], np.random.default_rng(0), where=1.5)


def test_target_questions_give_the_task_and_ask_where_its_cube_is():
    from xr1_policy_node.model.prompt import TASK_LINE

    assert named_colour("put the red cube in the bin") == "red"
    assert named_colour("Place the green block into the bin.") == "green"
    assert named_colour("put the cube in the bin") is None  # no colour: no target question
    assert named_colour("put the red and the green cube in the bin") is None
    images = {"ego": view(RED, GREEN), "left_wrist": view(GREEN), "right_wrist": view()}
    q, a = target_question(images, "ego", "put the green cube in the bin")
    assert q.startswith(TASK_LINE + "put the green cube in the bin\n")
    assert a == where_answer(images["ego"], "green") != where_answer(images["ego"], "red")
    assert target_question(images, "left_wrist", "put the red cube in the bin")[1] == NOT_IN_VIEW
    assert target_question(images, "ego", "put it in the bin") is None
    # a share of them; an instruction without a colour gets another question
    instr = ["put the red cube in the bin", "put it in the bin"] * 20
    qa = view_questions([images] * 40, np.random.default_rng(0), target=1.0, instructions=instr)
    assert all(q.startswith(TASK_LINE) for q, _ in qa[::2])
    assert not any(q.startswith(TASK_LINE) for q, _ in qa[1::2])
    assert view_questions([images] * 40, np.random.default_rng(0), target=0.0,
                          instructions=instr) == view_questions([images] * 40,
                                                                np.random.default_rng(0))
    with pytest.raises(ValueError, match="instruction"):
        view_questions([images], np.random.default_rng(0), target=0.5)
    with pytest.raises(ValueError, match="target"):
        view_questions([images], np.random.default_rng(0), target=2.0, instructions=["x"])


def test_a_target_question_shares_the_action_prompt_up_to_the_instructions_end():
    # Under causal attention those tokens' keys and values are then the ones the DiT reads.
    from xr1_policy_node.model.prompt import TASK_LINE, Preprocessor, load_tokenizer
    from xr1_policy_node.train.preset import small_config

    cfg = small_config()
    pre = Preprocessor(cfg, load_tokenizer())
    side = int(round(cfg.max_pixels ** 0.5))
    images = {cam: np.full((side, side, 3), TABLE, np.uint8) for cam in cfg.cameras}
    images["ego"][10:20, 10:20] = RED
    instruction = "put the red cube in the bin"
    action_ids = pre.sample(images, instruction)[0]
    q, a = target_question(images, "ego", instruction)
    inputs, labels = pre.question_batch([(images, q, a)])
    question_ids = inputs.input_ids[0].tolist()
    n = len(pre._text(pre._views_text(images) + f"\n{TASK_LINE}{instruction}"))
    assert question_ids[:n] == action_ids[:n]
    assert question_ids[n] != action_ids[n]  # then the question, then " /no_cot"


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="colour"):
        colour_pixels(view(), "blue")
    with pytest.raises(ValueError, match="uint8"):
        colour_pixels(np.zeros((4, 4, 3), np.float32), "red")
    with pytest.raises(ValueError, match="no question"):
        view_question({"ego": view()}, "ego")


def test_sample_batch_carries_questions_only_when_asked(tiny_demo):
    from xr1_policy_node.data.dataset import arrays_from_bags
    from xr1_policy_node.data.reader import ReaderOptions
    from xr1_policy_node.train.first_frame_bench import bench_config
    from xr1_policy_node.train.loop import sample_batch

    bag, _, _ = tiny_demo
    d, _ = arrays_from_bags([bag], bench_config(), ReaderOptions(require_success=False,
                                                                 min_samples=1))
    idx = np.arange(min(4, len(d.states)))
    assert sample_batch(d, idx).questions is None
    batch = sample_batch(d, idx, np.random.default_rng(0))
    assert len(batch.questions) == len(idx)
    for obs, (q, a) in zip(batch.observations, batch.questions, strict=True):
        wrist = next(v for v, text in QUESTIONS.items() if text == q)
        assert a == answer(visible_cubes(obs.images[wrist]))
    # where questions, answered from the views the model is shown
    batch = sample_batch(d, idx, np.random.default_rng(0), where=1.0)
    for obs, (q, a) in zip(batch.observations, batch.questions, strict=True):
        cam = next(c for c in ("ego", "left_wrist", "right_wrist") if c.replace("_", " ") in q)
        assert a == where_answer(obs.images[cam], "red" if "red" in q else "green")
    # target questions: the instruction's own cube
    batch = sample_batch(d, idx, np.random.default_rng(0), target=1.0)
    for obs, instr, (q, a) in zip(batch.observations, batch.instructions, batch.questions,
                                  strict=True):
        cam = next(c for c in ("ego", "left_wrist", "right_wrist") if c.replace("_", " ") in q)
        assert instr in q and a == where_answer(obs.images[cam], named_colour(instr))
