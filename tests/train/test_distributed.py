"""Training over several processes: torchrun, gloo on the CPU, the tiny xr1-small config.

  * 2 processes x 1 micro-batch and 1 process x 2 micro-batches (the same global batch) give
    the same per-step losses and weights, within TOL (float32: only the order in which the
    gradients are summed differs);
  * a 2-process run killed with SIGKILL mid-run resumes, on 2 processes or on 1, to what the
    uninterrupted run computed; a resume that would change the micro-batch size is refused;
  * the same run sharded (FSDP) computes the same losses, and its checkpoint resumes in one
    process;
  * `torchrun -m xr1_policy_node.train` on a demo bag computes what the plain command does;
  * a rank whose step raises (a NaN in its samples) or that dies (SIGKILL) ends every rank
    with a nonzero exit and a message naming the failure, well within the group's timeout,
    and the last checkpoint stays loadable.
The 2-process runs of the same script start together (one wait for the imports).
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from dist_worker import INSTRUCTIONS, options, split, synthetic, untied_checkpoint
from safetensors.torch import load_file

from xr1_policy_node.data.dataset import norm_stats
from xr1_policy_node.model.checkpoint import load_checkpoint
from xr1_policy_node.train.loop import FineTuner
from xr1_policy_node.train.preset import init_small_checkpoint
from xr1_policy_node.train.state import read_train_state

WORKER = Path(__file__).with_name("dist_worker.py")
STEPS, BATCH = 6, 4
TIMEOUT_S = 30.0  # the workers' process-group timeout: every failure must end the run sooner
TOL = 1e-5  # relative, on every loss term (and DDP's weights); measured: 6e-8 (see test)
# FSDP's reduce-scatter sums in another order than DDP's all-reduce; AdamW divides each
# update by the gradient's own scale, so on weights whose gradients are near zero those
# rounding differences become lr-sized: measured 3e-4 of the tensor's largest weight
FSDP_WEIGHT_TOL = 2e-3
LAUNCH_S = 240  # a torchrun run's wall limit here (2 shared cores: imports take 15 s loaded)


def _env() -> dict:
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def _torchrun(init: Path, out: Path, *extra: str, nproc: int = 2) -> subprocess.Popen:
    """torchrun of the worker, its output (both ranks and the launcher's) in out.log."""
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           f"--nproc_per_node={nproc}", str(WORKER), "--init", str(init), "--out", str(out),
           "--steps", str(STEPS), "--batch-size", str(BATCH), "--timeout", str(TIMEOUT_S), *extra]
    with open(out.with_suffix(".log"), "w") as log:
        return _timed(subprocess.Popen(cmd, env=_env(), stdout=log, stderr=subprocess.STDOUT,
                                       start_new_session=True))


def _log(proc: subprocess.Popen) -> str:
    return Path(proc.args[proc.args.index("--out") + 1]).with_suffix(".log").read_text()


def _finish(*procs: subprocess.Popen) -> list[tuple[int, str, float]]:
    """Wait for every run: (exit code, output, time.time() when it exited) each; the exit
    times are taken by a thread per run, so a run is timed even while the test waits on
    another."""
    ended = [p.ended.result() for p in procs]
    return [(p.returncode, _log(p), t) for p, t in zip(procs, ended, strict=True)]


def _timed(proc: subprocess.Popen) -> subprocess.Popen:
    def wait() -> float:
        try:
            proc.wait(timeout=LAUNCH_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return float("inf")  # a hang: every check of the run fails on its time
        return time.time()

    proc.ended = concurrent.futures.ThreadPoolExecutor(1).submit(wait)
    return proc


def _history(out: Path) -> list[dict]:
    return json.loads((out / "last" / "train_state.json").read_text())["history"]


def _step_of(out: Path) -> int:
    try:
        return int(json.loads((out / "last" / "train_state.json").read_text())["step"])
    except (OSError, ValueError, KeyError):
        return 0


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(a), abs(b), 1e-12)


def _max_loss_diff(ha: list[dict], hb: list[dict]) -> float:
    assert [h["step"] for h in ha] == [h["step"] for h in hb]
    assert [sorted(h) for h in ha] == [sorted(h) for h in hb]
    return max(_rel(a[k], b[k]) for a, b in zip(ha, hb, strict=True) for k in a if k != "step")


def _max_weight_diff(a: Path, b: Path) -> float:
    wa, wb = load_file(str(a / "last" / "model.safetensors")), load_file(str(b / "last" / "model.safetensors"))
    assert wa.keys() == wb.keys()
    return max(float((wa[k] - wb[k]).abs().max() / wa[k].abs().max().clamp_min(1e-12)) for k in wa)


def _one_process(init: Path, out: Path, grad_accum: int, steps: int = STEPS) -> FineTuner:
    """The same training as a worker's, in this process (world size 1, no process group)."""
    args = type("Args", (), {"steps": steps, "batch_size": BATCH, "grad_accum": grad_accum,
                             "ckpt_every": 2, "seed": 0, "shard": "none",
                             "precision": "saved"})()
    arrays = synthetic()
    train_idx, val_idx = split(arrays)
    norm = norm_stats(arrays.states[train_idx], arrays.actions[train_idx])
    return FineTuner(init, arrays, train_idx, val_idx, norm, out, options(args))


CLI_ARGS = ("--steps", "3", "--batch-size", "4", "--val-episodes", "0", "--include-failed",
            "--ckpt-every", "2")


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_demo):
    """Every 2-process run, started at once: uninterrupted, killed mid-run, FSDP killed
    mid-run, a rank that raises, a rank that dies, the CLI on a demo bag, a model with an unused weight. Returns their
    directories and (exit code, output, exit time)."""
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("dist")
    init = init_small_checkpoint(root / "init", seed=3, instructions=list(INSTRUCTIONS),
                                 tokenizer="words")
    dirs = {name: root / name for name in ("whole", "killed", "fsdp", "raises", "dies", "cli",
                                           "untied")}
    for d in dirs.values():
        d.mkdir()
    cli = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "xr1_policy_node.train", "--data", str(tiny_demo[0]), "--init", str(init),
           "--out", str(dirs["cli"]), "--cache", str(root / "cli_cache"), *CLI_ARGS]
    with open(dirs["cli"].with_suffix(".log"), "w") as log:
        cli_run = _timed(subprocess.Popen(cli, env=_env(), stdout=log, stderr=subprocess.STDOUT,
                                          start_new_session=True))
    procs = {"cli": cli_run,
             "whole": _torchrun(init, dirs["whole"]),
             "killed": _torchrun(init, dirs["killed"], "--pause-after", "3"),
             "fsdp": _torchrun(init, dirs["fsdp"], "--pause-after", "3", "--shard", "fsdp"),
             "raises": _torchrun(init, dirs["raises"], "--poison-step", "3"),
             "dies": _torchrun(init, dirs["dies"], "--die-after", "3"),
             "untied": _torchrun(untied_checkpoint(root / "untied_init"), dirs["untied"],
                                 "--steps", "2")}
    # the killed run: SIGKILL to torchrun and both ranks once both have done step 3 (step 2
    # checkpointed, step 3 not)
    deadline = time.monotonic() + LAUNCH_S
    for name in ("killed", "fsdp"):
        while _log(procs[name]).count("paused after step 3") < 2:
            assert procs[name].poll() is None, _log(procs[name])[-3000:]
            assert time.monotonic() < deadline, f"the run to kill ({name}) never reached step 3"
            time.sleep(0.1)
        os.killpg(procs[name].pid, signal.SIGKILL)
    done = dict(zip(procs, _finish(*procs.values()), strict=True))
    return init, dirs, done


def test_two_processes_compute_the_losses_of_one(runs, tmp_path):
    init, dirs, done = runs
    rc, out, ended = done["whole"]
    assert rc == 0 and ended < float("inf"), out[-3000:]
    one = _one_process(init, tmp_path / "one", grad_accum=2)  # 1 process x 2 micro-batches of 2
    one.run(progress=False)
    loss_diff = _max_loss_diff(_history(dirs["whole"]), one.history)
    weight_diff = _max_weight_diff(dirs["whole"], tmp_path / "one")
    print(f"1 vs 2 processes, {STEPS} steps: max relative loss difference {loss_diff:.2e}, "
          f"weights {weight_diff:.2e}")
    assert loss_diff <= TOL and weight_diff <= TOL
    # rank 0's TensorBoard scalars: every loss term, LR, grad norm, samples/s, one per step
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "one" / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"loss/total", "loss/flow", "loss/wta", "loss/score", "lr", "grad_norm",
            "samples_per_s", "val/mse"} <= tags
    assert [e.step for e in events.Scalars("loss/total")] == list(range(1, STEPS + 1))
    assert [e.value for e in events.Scalars("grad_norm")] == pytest.approx(
        [h["grad_norm"] for h in one.history])
    # the micro-batch is what the losses depend on: 1 x 4 draws other noise (the test can fail)
    other = _one_process(init, tmp_path / "other", grad_accum=1, steps=1)
    other.run(progress=False)
    assert _rel(other.history[0]["total"], one.history[0]["total"]) > 100 * TOL


def _ranks_alive(out: Path) -> list[int]:
    """Pids of the worker processes still running for the run writing `out`."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if str(WORKER).encode() in cmd and str(out).encode() in cmd:
            pids.append(int(proc.name))
    return pids


def test_a_killed_run_resumes_on_two_processes_or_on_one(runs, tmp_path):
    init, dirs, done = runs
    killed, whole = dirs["killed"], _history(dirs["whole"])
    assert done["killed"][0] == -signal.SIGKILL
    # torchrun's ranks run in sessions of their own: killed with the launcher's group they are
    # not, and end by themselves once their launcher is gone (train/distributed.py), in ~1 s
    wait_s = 30.0
    deadline = time.monotonic() + wait_s
    while _ranks_alive(killed) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _ranks_alive(killed), f"ranks of the killed run still alive after {wait_s} s"
    at = _step_of(killed)
    assert at == 2  # the last checkpoint before the kill
    on_one = tmp_path / "on_one"
    shutil.copytree(killed, on_one)

    rc, out, _ = _finish(_torchrun(init, killed))[0]  # resumed on 2 processes
    assert rc == 0, out[-3000:]
    assert f"resumed from {killed / 'last'} at step {at}" in out
    assert _history(killed) == whole  # the same process count: bit for bit
    for name in ("model.safetensors", "optimizer.safetensors"):
        a, b = load_file(str(killed / "last" / name)), load_file(str(dirs["whole"] / "last" / name))
        assert all(torch.equal(a[k], b[k]) for k in a), name

    with pytest.raises(ValueError, match=r"micro-batches of 2 samples .* use --grad-accum 2"):
        _one_process(init, on_one, grad_accum=1)  # 1 x 4 would change what the run computes
    one = _one_process(init, on_one, grad_accum=2)
    assert one.step == at
    one.run(progress=False)
    assert one.history[:at] == whole[:at]
    loss_diff, weight_diff = _max_loss_diff(one.history, whole), _max_weight_diff(on_one, dirs["whole"])
    print(f"killed on 2, resumed on 1 process vs never interrupted: max relative loss "
          f"difference {loss_diff:.2e}, weights {weight_diff:.2e}")
    assert loss_diff <= TOL and weight_diff <= TOL


def test_a_sharded_run_computes_the_same_and_resumes_on_one_process(runs, tmp_path):
    """FSDP (fully_shard over 2 processes): the losses of DDP; its checkpoint, gathered by
    rank 0 in the single-process format, resumes in one process to the DDP run's end."""
    init, dirs, done = runs
    assert done["fsdp"][0] == -signal.SIGKILL
    whole = _history(dirs["whole"])
    assert _step_of(dirs["fsdp"]) == 2
    assert _max_loss_diff(_history(dirs["fsdp"]), whole[:2]) <= TOL
    one = _one_process(init, dirs["fsdp"], grad_accum=2)
    assert one.step == 2
    one.run(progress=False)
    assert _max_loss_diff(one.history, whole) <= TOL
    weight_diff = _max_weight_diff(dirs["fsdp"], dirs["whole"])
    print(f"FSDP then 1 process vs DDP: max relative loss difference "
          f"{_max_loss_diff(one.history, whole):.2e}, weights {weight_diff:.2e}")
    assert weight_diff <= FSDP_WEIGHT_TOL


def test_the_cli_under_torchrun_trains_as_one_process_does(runs, tmp_path, tiny_demo):
    """`torchrun -m xr1_policy_node.train` on a demo bag: rank 0 builds the cache and writes
    the run; the plain command with --grad-accum 2 (the same micro-batches) computes the same."""
    from xr1_policy_node.train.__main__ import main

    init, dirs, done = runs
    rc, out, _ = done["cli"]
    assert rc == 0, out[-3000:]
    assert "2 process(es) on cpu, ddp, saved, micro-batches of 2" in out
    assert (dirs["cli"] / "tensorboard").is_dir() and (dirs["cli"] / "loss.png").is_file()
    cache = dirs["cli"].parent / "cli_cache"
    assert (cache / "index.json").is_file()  # built by rank 0, read by both
    one = tmp_path / "one"
    assert main(["--data", str(tiny_demo[0]), "--init", str(init), "--out", str(one),
                 "--cache", str(cache), "--grad-accum", "2", *CLI_ARGS]) == 0
    two = json.loads((dirs["cli"] / "history.json").read_text())
    assert _max_loss_diff(json.loads((one / "history.json").read_text()), two) <= TOL


def test_ddp_trains_a_model_with_a_weight_no_loss_uses(runs):
    """An untied LM head (xr1-10b's) gets no gradient here; DDP's next step would raise."""
    _, dirs, done = runs
    rc, out, _ = done["untied"]
    assert rc == 0, out[-3000:]
    assert [h["step"] for h in _history(dirs["untied"])] == [1, 2]


def _stamps(out: str) -> dict[int, float]:
    return {int(r): float(t) for r, t in re.findall(r"rank (\d) at t=([0-9.]+)", out)}


def _last_checkpoint_loads(out: Path, step: int) -> None:
    model, _, _ = load_checkpoint(out / "last")
    assert model.cfg.name == "xr1-small"
    assert read_train_state(out / "last")[1]["step"] == step
    assert not (out / "last.tmp").exists()


def test_a_rank_whose_step_raises_ends_every_rank_with_its_error(runs):
    _, dirs, done = runs
    rc, out, ended = done["raises"]
    assert rc != 0 and ended < float("inf"), out[-3000:]
    assert "rank 1 at t=" in out and "failed: ValueError: actions must be finite" in out
    assert re.search(r"rank 0 at t=[0-9.]+: rank 1 of 2 failed at step 3 \(micro-batch 1\): "
                     r"ValueError: actions must be finite", out), out[-3000:]
    t = _stamps(out)
    assert set(t) == {0, 1} and abs(t[0] - t[1]) < TIMEOUT_S  # told at once, no timeout waited
    print(f"rank 1's step raised; rank 0 said so {t[0] - t[1]:+.1f} s later, torchrun ended "
          f"{ended - t[1]:.1f} s later")
    assert ended - t[1] < TIMEOUT_S
    _last_checkpoint_loads(dirs["raises"], 2)


def test_a_rank_that_dies_ends_every_rank(runs):
    _, dirs, done = runs
    rc, out, ended = done["dies"]
    assert rc != 0
    t = _stamps(out)
    assert "killing myself after step 3" in out
    assert "Signal 9 (SIGKILL) received" in out  # torchrun's summary names the dead rank
    # rank 0 says why it stopped: the launcher's SIGTERM, or the collective that lost rank 1
    assert ("[train rank 0 of 2] stopped by SIGTERM" in out
            or "rank 0 of 2 lost the other ranks" in out), out[-3000:]
    print(f"rank 1 killed; torchrun ended {ended - t[1]:.1f} s later")
    assert ended - t[1] < TIMEOUT_S
    _last_checkpoint_loads(dirs["dies"], 2)


def test_resume_refuses_another_micro_batch_with_the_size_it_needs(tmp_path):
    from xr1_policy_node.train.global_batch import BatchPlan

    saved = BatchPlan(8, world=2, accum=2).describe()  # micro-batches of 2
    with pytest.raises(ValueError, match="use --grad-accum 4"):
        BatchPlan(8, world=1, accum=1).check_resume(saved, "runs/x/last")
    BatchPlan(8, world=1, accum=4).check_resume(saved, "runs/x/last")
    BatchPlan(8, world=4, accum=1).check_resume(saved, "runs/x/last")
    with pytest.raises(ValueError, match="multiple of processes x --grad-accum"):
        BatchPlan(6, world=4, accum=1)
    assert np.array_equal(BatchPlan(8, 2).samples(0, 5, np.arange(10), None),
                          BatchPlan(8, 1, 4).samples(0, 5, np.arange(10), None))


def test_the_memory_table_counts_every_parameter_and_shards_the_states():
    from xr1_policy_node.model.param_count import count_parameters
    from xr1_policy_node.model.presets import get_preset
    from xr1_policy_node.train.memory import GB, estimate

    cfg = get_preset("xr1-5b")
    p = count_parameters(cfg)["total"]
    one = estimate(cfg, 1, "ddp", "bf16", 4)
    assert one["weights"] == round(4 * p / GB, 1) and one["adamw"] == round(8 * p / GB, 1)
    pure = estimate(cfg, 1, "ddp", "saved", 4)  # the preset's bf16 throughout
    assert pure["weights"] == round(2 * p / GB, 1) and "bf16_copy" not in pure
    sharded = estimate(cfg, 8, "fsdp", "bf16", 4)
    assert sharded["adamw"] == round(8 * p / 8 / GB, 1)
    assert sharded["activations"] == one["activations"] > 0
    assert sharded["total"] < 80 < one["total"]  # FSDP fits an 80 GB GPU, one GPU does not
