"""Questions about what each wrist camera sees, answered from the image itself.

Vision-language co-training data (the paper's L_NTP, on the robot's own views): "Which cube
does the left wrist camera see?" - "the red cube". The answer needs no instruction, and that is
the point. The arm to use is the named colour's side, an XOR of the word and the view that the
action loss alone leaves at chance once the cubes can lie anywhere. A word-free target next to
it lets the VLM learn to see which cube is where first (checkpoints/README.md, "Seeing before
binding"). The answers come from the pixels by a colour rule, so any recording can be used.

"Where" questions ask the same of a cube's place: "Where does the ego camera see the red
cube?" - "row 2, column 3" (the cell of a GRID x GRID split of the view that holds the colour's
pixels' centroid). The reach needs the named cube's place, and the action loss alone taught
the full-task policy to reach for where cubes are on average (checkpoints/README.md).

"Target" questions ask where a view shows the cube the task names: the action prompt's task
line and instruction, then "Where does the ego camera see that cube?". With both cubes on one
side the arm is the same for either, and the first chunk picked between them at chance
(checkpoints/README.md): this asks for exactly that binding of the word to a place, with a
classification loss. Under causal attention the tokens up to the instruction's end are the
action prompt's own, the ones the DiT reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from xr1_policy_node.model.prompt import TASK_LINE

# The cubes' RGB in sim_bridge/assets/pick_place.xml: red (0.85, 0.1, 0.1), green (0.1, 0.75,
# 0.2). Nothing else in the scene has a channel this far above the other two.
CUBE_CHANNELS = {"red": 0, "green": 1}
MARGIN = 60  # 8-bit levels the colour's channel must exceed both others by
QUESTIONS = {
    "left_wrist": "Which cube does the left wrist camera see?",
    "right_wrist": "Which cube does the right wrist camera see?",
}
CAMERA_NAMES = {"ego": "the ego camera", "left_wrist": "the left wrist camera",
                "right_wrist": "the right wrist camera"}
GRID = 8  # rows and columns of the cells a "where" answer names
NOT_IN_VIEW = "not in view"


def colour_mask(image: np.ndarray, colour: str) -> np.ndarray:
    """(H, W) bool: the pixels of an (H, W, 3) uint8 RGB view clearly the named cube's colour."""
    if colour not in CUBE_CHANNELS:
        raise ValueError(f"colour must be one of {sorted(CUBE_CHANNELS)}, got {colour!r}")
    im = np.asarray(image)
    if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got {im.shape} {im.dtype}")
    im = im.astype(np.int16)
    c = CUBE_CHANNELS[colour]
    others = [k for k in range(3) if k != c]
    return (im[..., c] > im[..., others[0]] + MARGIN) & (im[..., c] > im[..., others[1]] + MARGIN)


def colour_pixels(image: np.ndarray, colour: str) -> int:
    """Pixels of an (H, W, 3) uint8 RGB view that are clearly the named cube's colour."""
    return int(colour_mask(image, colour).sum())


def visible_cubes(image: np.ndarray, min_pixels: int = 1) -> list[str]:
    """The cube colours a view shows (at least min_pixels each), in CUBE_CHANNELS order."""
    return [c for c in CUBE_CHANNELS if colour_pixels(image, c) >= min_pixels]


def answer(colours: Sequence[str]) -> str:
    if not colours:
        return "no cube"
    return "the " + " and the ".join(colours) + (" cube" if len(colours) == 1 else " cubes")


def where_answer(image: np.ndarray, colour: str) -> str:
    """The GRID cell (1-based, row from the top) of the colour's pixels' centroid, or that the
    view does not show it."""
    rows, cols = np.nonzero(colour_mask(image, colour))
    if rows.size == 0:
        return NOT_IN_VIEW
    h, w = image.shape[:2]
    r = min(GRID - 1, int(rows.mean() + 0.5) * GRID // h)
    c = min(GRID - 1, int(cols.mean() + 0.5) * GRID // w)
    return f"row {r + 1}, column {c + 1}"


WHERE_ANSWERS = (NOT_IN_VIEW,) + tuple(f"row {r}, column {c}" for r in range(1, GRID + 1)
                                      for c in range(1, GRID + 1))
# every answer there is: the loss scores an answer's tokens against these only
ANSWERS = tuple(answer(c) for c in ([], ["red"], ["green"], ["red", "green"])) + WHERE_ANSWERS


def view_question(images: Mapping[str, np.ndarray], view: str) -> tuple[str, str]:
    """(question, answer) about one wrist view of an observation."""
    if view not in QUESTIONS:
        raise ValueError(f"no question about view {view!r}; views: {sorted(QUESTIONS)}")
    return QUESTIONS[view], answer(visible_cubes(images[view]))


def where_question(images: Mapping[str, np.ndarray], view: str, colour: str) -> tuple[str, str]:
    """(question, answer): where one view of an observation shows the named cube."""
    if view not in CAMERA_NAMES:
        raise ValueError(f"no camera {view!r}; cameras: {sorted(CAMERA_NAMES)}")
    return (f"Where does {CAMERA_NAMES[view]} see the {colour} cube?",
            where_answer(images[view], colour))


def named_colour(instruction: str) -> str | None:
    """The one cube colour an instruction names, or None (none, or more than one)."""
    words = set(instruction.lower().replace(".", " ").replace(",", " ").split())
    named = [c for c in CUBE_CHANNELS if c in words]
    return named[0] if len(named) == 1 else None


def target_question(images: Mapping[str, np.ndarray], view: str, instruction: str
                    ) -> tuple[str, str] | None:
    """(question, answer): where one view shows the cube the instruction names; None when the
    instruction names no single cube colour."""
    if view not in CAMERA_NAMES:
        raise ValueError(f"no camera {view!r}; cameras: {sorted(CAMERA_NAMES)}")
    colour = named_colour(instruction)
    if colour is None:
        return None
    return (f"{TASK_LINE}{instruction}\nWhere does {CAMERA_NAMES[view]} see that cube?",
            where_answer(images[view], colour))


def view_questions(images: Sequence[Mapping[str, np.ndarray]], rng: np.random.Generator,
                   where: float = 0.0, target: float = 0.0,
                   instructions: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """One question per observation: with probability `target`, where a view drawn at random
    shows the cube its instruction names; else with probability `where`, where a view drawn at
    random shows a cube drawn at random; otherwise which cubes a wrist view drawn at random
    shows."""
    for name, p in (("where", where), ("target", target)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
    if target > 0 and (instructions is None or len(instructions) != len(images)):
        raise ValueError("target questions need one instruction per observation")
    views, cameras, colours = sorted(QUESTIONS), sorted(CAMERA_NAMES), sorted(CUBE_CHANNELS)
    out = []
    for k, im in enumerate(images):
        if target > 0 and rng.random() < target:  # (target 0 keeps the draws of before)
            qa = target_question(im, cameras[int(rng.integers(len(cameras)))], instructions[k])
            if qa is not None:
                out.append(qa)
                continue
        if where > 0 and rng.random() < where:  # (where 0 keeps the draws of before)
            out.append(where_question(im, cameras[int(rng.integers(len(cameras)))],
                                      colours[int(rng.integers(len(colours)))]))
        else:
            out.append(view_question(im, views[int(rng.integers(len(views)))]))
    return out
