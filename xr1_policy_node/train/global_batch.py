"""A training step's global batch, the same however many processes share it.

The batch of step s is drawn from (seed, s) alone: every rank draws the same list of global
samples and takes its own micro-batches of it. The global batch of B samples is cut into
M = world x accum micro-batches of m = B / M samples; rank r runs micro-batches
r*accum .. (r+1)*accum - 1, one forward and backward each. Everything random in a micro-batch
(the flow noise, tau, the clean prefix, the view questions) is drawn from a generator seeded
by (seed, s, its number j), never by the rank. The step's loss is the mean of the M
micro-batch losses (equal sizes, so the plain mean over ranks and accumulation steps is the
global one), and so the same for 2 processes x 1 as for 1 process x 2: only the order in
which gradients are summed differs (float rounding). The micro-batch size m is what a
resumed run must keep (`check_resume`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Streams of the run's seed, kept apart: the batch's samples, the loss's torch draws, the
# view questions' numpy draws.
_SAMPLES, _NOISE, _QUESTIONS = 0, 1, 2


@dataclass(frozen=True)
class BatchPlan:
    batch_size: int  # the global batch: samples per optimiser step, over all ranks
    world: int = 1  # processes
    accum: int = 1  # micro-batches per process per step (gradient accumulation)

    def __post_init__(self) -> None:
        if self.batch_size < 1 or self.world < 1 or self.accum < 1:
            raise ValueError(f"batch size {self.batch_size}, {self.world} processes and "
                             f"--grad-accum {self.accum} must all be >= 1")
        if self.batch_size % (self.world * self.accum):
            raise ValueError(
                f"--batch-size {self.batch_size} must be a multiple of processes x --grad-accum "
                f"= {self.world} x {self.accum} = {self.world * self.accum}: each micro-batch "
                f"holds the same number of samples, so that the mean over them is the batch's")

    @property
    def micro(self) -> int:
        """Samples in one micro-batch (one forward pass)."""
        return self.batch_size // (self.world * self.accum)

    def samples(self, seed: int, step: int, pool: np.ndarray, p: np.ndarray | None) -> np.ndarray:
        """The global batch of `step`: batch_size draws from `pool`, with replacement."""
        rng = np.random.default_rng([seed, _SAMPLES, step])
        return rng.choice(pool, size=self.batch_size, replace=True, p=p)

    def micro_batches(self, rank: int) -> range:
        """The numbers j of this rank's micro-batches; micro-batch j is samples[j*m:(j+1)*m]."""
        return range(rank * self.accum, (rank + 1) * self.accum)

    def describe(self) -> dict:
        return {"batch_size": self.batch_size, "world_size": self.world,
                "grad_accum": self.accum, "micro_batch": self.micro}

    def check_resume(self, saved: dict, where: str) -> None:
        """Refuse to resume a run whose micro-batches held another number of samples: its
        noise was drawn per micro-batch, so the run would not go on as it began."""
        m = int(saved["micro_batch"])
        if m == self.micro:
            return
        hint = "start in a fresh --out directory"
        if self.batch_size % (m * self.world) == 0:
            hint = (f"with {self.world} process(es) use --grad-accum "
                    f"{self.batch_size // (m * self.world)}")
        raise ValueError(
            f"{where} was trained with micro-batches of {m} samples (--batch-size "
            f"{saved['batch_size']} over {saved['world_size']} process(es) x --grad-accum "
            f"{saved['grad_accum']}); this start makes them {self.micro} ({self.batch_size} over "
            f"{self.world} x {self.accum}), which changes the losses it would compute: {hint}")


def micro_seed(seed: int, step: int, j: int) -> int:
    """The torch seed of micro-batch j of `step` (flow noise, tau, prefix draws)."""
    return int(np.random.SeedSequence([seed, _NOISE, step, j]).generate_state(1, np.uint64)[0]
               >> np.uint64(1))


def question_rng(seed: int, step: int, j: int) -> np.random.Generator:
    """The numpy generator of micro-batch j's view questions."""
    return np.random.default_rng([seed, _QUESTIONS, step, j])
