"""The episode the controller is in: the instruction, its id, and the stop before it starts."""

from __future__ import annotations

import math


class Episode:
    """A new instruction starts an episode (after a smooth stop of the old motion); an empty
    one pauses. The executor role has no instructions: it runs whatever chunks arrive."""

    def __init__(self, always_active: bool = False) -> None:
        self.instruction = ""
        self.id = 0
        self.active = always_active
        self.start = -math.inf  # when the current episode began (node clock)
        self.stopping = False  # come to rest before the new episode's motion starts

    def begin(self, text: str, now: float) -> None:
        self.instruction = text
        self.id += 1
        self.active = True
        self.stopping = True
        self.start = now

    def pause(self) -> None:
        self.instruction = ""
        self.active = False
        self.stopping = True

    def came_to_rest(self) -> None:
        self.stopping = False

    def time_jumped(self, now: float) -> None:
        self.start = min(self.start, now)
