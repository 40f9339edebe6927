"""Questions about what each wrist camera sees, answered from the image itself.

Vision-language co-training data (the paper's L_NTP, on the robot's own views): "Which cube
does the left wrist camera see?" - "the red cube". The answer needs no instruction, and that is
the point. The arm to use is the named colour's side, an XOR of the word and the view that the
action loss alone leaves at chance once the cubes can lie anywhere. A word-free target next to
it lets the VLM learn to see which cube is where first (checkpoints/README.md, "Seeing before
binding"). The answers come from the pixels by a colour rule, so any recording can be used.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

# The cubes' RGB in sim_bridge/assets/pick_place.xml: red (0.85, 0.1, 0.1), green (0.1, 0.75,
# 0.2). Nothing else in the scene has a channel this far above the other two.
CUBE_CHANNELS = {"red": 0, "green": 1}
MARGIN = 60  # 8-bit levels the colour's channel must exceed both others by
QUESTIONS = {
    "left_wrist": "Which cube does the left wrist camera see?",
    "right_wrist": "Which cube does the right wrist camera see?",
}


def colour_pixels(image: np.ndarray, colour: str) -> int:
    """Pixels of an (H, W, 3) uint8 RGB view that are clearly the named cube's colour."""
    if colour not in CUBE_CHANNELS:
        raise ValueError(f"colour must be one of {sorted(CUBE_CHANNELS)}, got {colour!r}")
    im = np.asarray(image)
    if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got {im.shape} {im.dtype}")
    im = im.astype(np.int16)
    c = CUBE_CHANNELS[colour]
    others = [k for k in range(3) if k != c]
    return int(((im[..., c] > im[..., others[0]] + MARGIN)
                & (im[..., c] > im[..., others[1]] + MARGIN)).sum())


def visible_cubes(image: np.ndarray, min_pixels: int = 1) -> list[str]:
    """The cube colours a view shows (at least min_pixels each), in CUBE_CHANNELS order."""
    return [c for c in CUBE_CHANNELS if colour_pixels(image, c) >= min_pixels]


def answer(colours: Sequence[str]) -> str:
    if not colours:
        return "no cube"
    return "the " + " and the ".join(colours) + (" cube" if len(colours) == 1 else " cubes")


# every answer there is: the loss scores an answer's tokens against these only
ANSWERS = tuple(answer(c) for c in ([], ["red"], ["green"], ["red", "green"]))


def view_question(images: Mapping[str, np.ndarray], view: str) -> tuple[str, str]:
    """(question, answer) about one wrist view of an observation."""
    if view not in QUESTIONS:
        raise ValueError(f"no question about view {view!r}; views: {sorted(QUESTIONS)}")
    return QUESTIONS[view], answer(visible_cubes(images[view]))


def view_questions(images: Sequence[Mapping[str, np.ndarray]], rng: np.random.Generator
                   ) -> list[tuple[str, str]]:
    """One question per observation, about a wrist view drawn at random."""
    views = sorted(QUESTIONS)
    return [view_question(im, views[int(rng.integers(len(views)))]) for im in images]
