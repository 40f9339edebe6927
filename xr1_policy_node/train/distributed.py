"""The processes of one training run: where each one stands, and what they agree on.

A plain `python -m xr1_policy_node.train` is one process: world size 1, no process group, and
every method here is then local (a barrier returns, a mean is the value itself). Under
`torchrun --nproc_per_node N` the launcher's environment (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT) places this process; `init_world` joins the group with gloo on CPU
or NCCL on GPUs. torchrun is torch's own launcher, so no other dependency comes in (accelerate
would add one and wrap the same process group).

Failure: a rank whose part of a step raises tells the others through `agree` (one small
all-reduce per micro-batch, before its backward pass), and every rank raises with that rank's
error in its message. A rank that dies without a word (killed, out of memory) is found by the
others' next collective: gloo sees the peer's socket close; a rank that hangs is found when
the group's timeout (`timeout_s`) runs out. torchrun then stops the remaining ranks itself.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import timedelta

import torch

DEFAULT_TIMEOUT_S = 300.0  # a collective that waits this long on a peer ends the run
PREPARE_TIMEOUT_S = 6 * 3600.0  # the wait for rank 0's file work: data cache, checkpoints
MESSAGE_BYTES = 1024  # how much of a failed rank's error the others print


class RankFailed(RuntimeError):
    """Another rank of the run failed; the message names it and its error."""


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1
    local_rank: int = 0
    device: str = "cpu"  # this rank's compute device
    timeout_s: float = DEFAULT_TIMEOUT_S
    # a gloo group with the long timeout: waits on rank 0's file work (data, checkpoints)
    slow: object = field(default=None, compare=False, repr=False)

    @property
    def main(self) -> bool:
        """Rank 0: the one that writes checkpoints, reports and the progress bar."""
        return self.rank == 0

    @property
    def grouped(self) -> bool:
        return self.size > 1

    def _comm(self) -> torch.device:
        """Where collective tensors live: NCCL needs them on the GPU, gloo on the CPU."""
        import torch.distributed as dist

        return torch.device(self.device if dist.get_backend() == "nccl" else "cpu")

    @contextlib.contextmanager
    def collective(self, what: str) -> Iterator[None]:
        """Turn a collective's failure (gloo: a peer's socket closed, or the timeout ran out;
        NCCL's watchdog) into a RankFailed that says what was being waited for."""
        try:
            yield
        except (RuntimeError, ConnectionError) as e:
            if isinstance(e, RankFailed) or not self.grouped:
                raise
            raise RankFailed(f"rank {self.rank} of {self.size} lost the other ranks in {what}: "
                             f"{type(e).__name__}: {e} (a rank died, or did not answer within "
                             f"{self.timeout_s:g} s)") from e

    def barrier(self) -> None:
        if self.grouped:
            import torch.distributed as dist

            with self.collective("a barrier"):
                dist.barrier()

    def wait_for_main(self) -> None:
        """Every rank waits here until rank 0 has done its file work (the data cache, the init
        checkpoint, a checkpoint written), which may take longer than a step's timeout."""
        if self.grouped:
            import torch.distributed as dist

            with self.collective("the wait for rank 0's files"):
                dist.barrier(group=self.slow)

    def agree(self, error: BaseException | None, where: str) -> None:
        """Each rank says whether its part went well. One that failed re-raises its own error;
        the others raise RankFailed naming it (the lowest failed rank's error)."""
        if not self.grouped:
            if error is not None:
                raise error
            return
        import torch.distributed as dist

        dev = self._comm()
        flag = torch.tensor([self.size if error is None else self.rank], device=dev)
        with self.collective(f"the check of every rank's part {where}"):
            dist.all_reduce(flag, op=dist.ReduceOp.MIN)
            failed = int(flag.item())
        if failed == self.size:
            return
        text = torch.zeros(MESSAGE_BYTES, dtype=torch.uint8, device=dev)
        if self.rank == failed:
            raw = f"{where}: {type(error).__name__}: {error}".encode()[:MESSAGE_BYTES]
            text[:len(raw)] = torch.frombuffer(bytearray(raw), dtype=torch.uint8).to(dev)
        with self.collective(f"rank {failed}'s error message"):
            dist.broadcast(text, src=failed)
        if error is not None:
            raise error
        said = bytes(text.cpu().tolist()).rstrip(b"\0").decode(errors="replace")
        raise RankFailed(f"rank {failed} of {self.size} failed {said}")

    def mean(self, values: torch.Tensor) -> torch.Tensor:
        """The mean over ranks of a float tensor of the same shape on every rank."""
        if not self.grouped:
            return values
        import torch.distributed as dist

        t = values.detach().to(self._comm(), torch.float64).clone()
        with self.collective("the mean of the losses"):
            dist.all_reduce(t)
        return (t / self.size).to(values.device)

    def same(self, value: int, what: str) -> None:
        """Raise unless every rank holds the same integer `value` (a step resumed from)."""
        if not self.grouped:
            return
        import torch.distributed as dist

        t = torch.tensor([value, -value], device=self._comm())
        with self.collective(f"the check of {what}"):
            dist.all_reduce(t, op=dist.ReduceOp.MAX)
        hi, lo = int(t[0]), -int(t[1])
        if hi != lo:
            raise RuntimeError(f"ranks disagree on {what}: from {lo} to {hi} (rank {self.rank} "
                               f"has {value}); every rank must see the same --out directory")


def init_world(timeout_s: float = DEFAULT_TIMEOUT_S, device: str = "auto") -> World:
    """This process's place in the run. device: "auto" (this rank's GPU where there is one),
    "cpu" or "cuda"."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    rank, local = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() if device == "auto" else device == "cuda"
    if use_cuda and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device is visible to this process")
    dev = f"cuda:{local}" if use_cuda else "cpu"
    if use_cuda:
        torch.cuda.set_device(local)
    slow = None
    if size > 1:
        import torch.distributed as dist

        _end_with_launcher()

        dist.init_process_group(backend="nccl" if use_cuda else "gloo",
                                timeout=timedelta(seconds=timeout_s),
                                device_id=torch.device(dev) if use_cuda else None)
        slow = dist.new_group(backend="gloo", timeout=timedelta(seconds=PREPARE_TIMEOUT_S))
    return World(rank=rank, size=size, local_rank=local, device=dev, timeout_s=timeout_s,
                 slow=slow)


def _end_with_launcher(period_s: float = 1.0) -> None:
    """End this rank when the process that started it (torchrun's agent) is gone. A launcher
    killed with SIGKILL cannot stop its ranks, and a rank outside a collective (loading data,
    writing a checkpoint) would otherwise live on as an orphan holding its memory or GPU."""
    import signal
    import threading

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period_s)
        print(f"[train] the launcher (pid {parent}) is gone: this rank ends", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="xr1-launcher-watch", daemon=True).start()


def announce_sigterm(world: World) -> None:
    """Make SIGTERM end this rank with a line that says why: torchrun sends it to every rank
    left once one has failed."""
    import signal

    def stop(_signum, _frame):
        raise SystemExit(f"[train rank {world.rank} of {world.size}] stopped by SIGTERM: the "
                         f"launcher ends every rank once one has failed (that rank's error is "
                         f"in its log)")

    signal.signal(signal.SIGTERM, stop)


def close_world(world: World) -> None:
    if world.grouped:
        import signal

        # the launcher's SIGTERM may come while this rank exits anyway: let it end quietly
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()
