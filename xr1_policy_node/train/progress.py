"""What a run shows while it trains, from rank 0 only: the tqdm bar and TensorBoard scalars.

Scalars go to `<out>/tensorboard/` (`tensorboard --logdir <out>/tensorboard`): every loss
term under `loss/`, `val/mse`, `lr`, `grad_norm` and `samples_per_s` (global samples per
second of wall time, over all ranks). A resumed run appends to the same directory; TensorBoard
shows the steps it repeats after the one it resumed from.
"""

from __future__ import annotations

from pathlib import Path

from .distributed import World

TENSORBOARD_DIR = "tensorboard"
_NOT_LOSSES = ("step", "lr", "grad_norm", "val_mse")


class Progress:
    def __init__(self, world: World, out: Path, total: int, initial: int, show: bool) -> None:
        from tqdm import tqdm

        self.main = world.main
        self.bar = tqdm(total=total, initial=initial, desc="train", unit="step",
                        disable=not (show and self.main), mininterval=2.0)
        self.writer = None
        if self.main:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(Path(out) / TENSORBOARD_DIR))

    def step(self, rec: dict, samples_per_s: float) -> None:
        self.bar.update(1)
        self.bar.set_postfix(loss=f"{rec['total']:.3f}", flow=f"{rec['flow']:.3f}",
                             **({"val": f"{rec['val_mse']:.3f}"} if "val_mse" in rec else {}))
        if self.writer is None:
            return
        n = rec["step"]
        for key, value in rec.items():
            if key not in _NOT_LOSSES:
                self.writer.add_scalar(f"loss/{key}", value, n)
        self.writer.add_scalar("lr", rec["lr"], n)
        self.writer.add_scalar("grad_norm", rec["grad_norm"], n)
        self.writer.add_scalar("samples_per_s", samples_per_s, n)
        if "val_mse" in rec:
            self.writer.add_scalar("val/mse", rec["val_mse"], n)

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        self.bar.close()
        if self.writer is not None:
            self.writer.close()
