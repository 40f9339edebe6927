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
