"""BatchFront (the fleet role, no ROS): several inference-role Controllers share one worker.

On a fake clock with the synchronous InlineWorker (runtime/inline_worker.py) behind a real
WorkerSupervisor, the real scripted policy and JobRunner.infer_batch: batching, the window,
robots that drop out, starvation and a NaN that faults only its own robot, deterministically.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pytest

from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML
from xr1_policy_node.runtime.batch_worker import BatchFront
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.controller import Controller
from xr1_policy_node.runtime.inline_worker import InlineWorker
from xr1_policy_node.runtime.jobs import BatchRequest, InferRequest, JobRunner, PolicySpec
from xr1_policy_node.runtime.modes import Mode
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.scripted_policy import ScriptedPolicy
from xr1_policy_node.runtime.supervisor import WorkerSupervisor

DESC = RobotDescription.load(ROBOT_YAML)
IMG = np.zeros((32, 32, 3), np.uint8)
DT = 0.01
SPEC = PolicySpec(robot_description=str(ROBOT_YAML), scripted="wave")


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _front(clock: Clock, latency: float = 0.04, window: float = 0.005, max_batch: int = 0,
           runner_policy=None) -> tuple[BatchFront, InlineWorker]:
    worker = InlineWorker(SPEC, clock, latency)
    if runner_policy is not None:
        worker._runner._policy = runner_policy
    sup = WorkerSupervisor(lambda: worker, 10.0, 120.0)
    return BatchFront(sup, window, DT, max_batch, clock=clock), worker


@dataclass
class Robot:
    name: str
    ctl: Controller
    q: np.ndarray
    cameras: bool = True
    chunks: list = None  # (t, Chunk)


class Fleet:
    """N inference-role Controllers on one BatchFront, ticked as the fleet node ticks them:
    collect, every robot's inputs + tick, send_due; then the fake clock moves one period."""

    def __init__(self, n: int, trigger_remaining: int = 10, **front_kw) -> None:
        self.clock = Clock()
        self.front, self.worker = _front(self.clock, **front_kw)
        cfg = NodeConfig(role="inference", scripted_policy="wave", image_width=32,
                         image_height=32, trigger_remaining=trigger_remaining)
        self.robots = []
        for i in range(n):
            q = DESC.home.copy()
            q[DESC.index("waist_yaw")] += 0.1 * i  # each robot somewhere else
            ctl = Controller(cfg, MotionStage(DESC, cfg.control_dt),
                             self.front.port(f"robot{i + 1}"))
            self.robots.append(Robot(f"robot{i + 1}", ctl, q, chunks=[]))
        self.ticks = 0

    def instruct(self, robot: Robot, text: str) -> None:
        robot.ctl.on_instruction(text.encode(), self.clock.t)

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            t = self.clock.t
            self.front.collect()
            for r in self.robots:
                r.ctl.on_joint_state(r.q, t, t)
                if r.cameras and self.ticks % 3 == 0:
                    for k in CAMERA_KEYS:
                        r.ctl.on_image(k, IMG, t, t)
                r.ctl.tick(t)
                r.chunks += [(t, c) for c in r.ctl.take_published()]
            self.front.send_due()
            self.ticks += 1
            self.clock.t = round(t + DT, 9)

    def batches(self) -> list[BatchRequest]:
        return [b for b in self.worker.submitted if isinstance(b, BatchRequest)]


def test_requests_due_together_go_as_one_batch_and_each_robot_gets_its_own_chunks():
    fleet = Fleet(2)
    a, b = fleet.robots
    fleet.instruct(a, "wave the waist")
    fleet.instruct(b, "put the red cube in the bin")
    fleet.run(4.0)
    batches = fleet.batches()
    assert batches and len(batches) == len(fleet.worker.submitted)  # only batches
    # Both robots start their episode in the same tick and ask at the same pace: together.
    assert sum(len(x.items) == 2 for x in batches) >= 0.8 * len(batches), fleet.front.sizes
    for robot in (a, b):
        assert len(robot.chunks) >= 4
        assert robot.ctl.mode(fleet.clock.t) == Mode.RUNNING
        for _, chunk in robot.chunks:  # computed from this robot's observation
            np.testing.assert_allclose(chunk.reference_q, robot.q)
            assert chunk.episode_id == 1
    for x in batches:  # each item carries its own robot's instruction
        assert {i.instruction for i in x.items} <= {"wave the waist",
                                                   "put the red cube in the bin"}
        assert len({i.instruction for i in x.items}) == len(x.items)
    assert fleet.front.max_wait <= fleet.front.window_s + 1e-9


def _req(i: int) -> InferRequest:
    q = DESC.home.copy()
    return InferRequest(i, 1, 0.0, q, {k: IMG for k in CAMERA_KEYS}, f"robot {i}", q,
                        solve_ik=False)


def _ready(front: BatchFront) -> BatchFront:
    deadline = time.monotonic() + 60
    while not front.supervisor.ready:
        assert time.monotonic() < deadline
        front.collect()
    return front


@pytest.mark.parametrize("window, sent_after", [(0.0, 0), (0.005, 0), (0.01, 1), (0.025, 2),
                                                (0.03, 3), (0.031, 3), (0.2, 20)])
def test_a_request_waits_for_batch_mates_at_most_the_window(window, sent_after):
    clock = Clock()
    front, worker = _front(clock, window=window)
    p1, p2, p3 = (front.port(f"r{i}") for i in (1, 2, 3))
    _ready(front)
    assert p1.submit(_req(1))
    ticks = 0
    while True:  # the node's tick: send_due, 10 ms, collect (the others never ask)
        front.send_due()
        if worker.submitted:
            break
        clock.t = round(clock.t + DT, 9)
        ticks += 1
        front.collect()
    # Sent at the last pump before it would wait longer than the window (pumps every 10 ms).
    assert ticks == sent_after and len(worker.submitted[0].items) == 1
    assert front.max_wait <= window + 1e-9


def test_a_batch_goes_at_once_when_every_robot_has_asked_or_it_is_full():
    clock = Clock()
    front, worker = _front(clock, window=1.0)
    ports = [front.port(f"r{i}") for i in range(3)]
    _ready(front)
    for i, p in enumerate(ports):
        front.send_due()
        assert not worker.submitted  # the window is long: wait for the others
        assert p.submit(_req(i))
    front.send_due()
    assert [len(b.items) for b in worker.submitted] == [3]
    assert not any(p.can_submit() for p in ports)  # the worker is busy: nobody asks now
    clock.t += 0.05
    front.collect()
    results = [p.poll() for p in ports]
    assert [r.request_id for r in results] == [0, 1, 2]  # each port its own answer
    assert all(p.can_submit() for p in ports)
    # max_batch: full at 2.
    front.max_batch = 2
    assert ports[0].submit(_req(10)) and ports[1].submit(_req(11))
    front.send_due()
    assert [len(b.items) for b in worker.submitted] == [3, 2]


def test_an_abandoned_request_still_waiting_is_replaced_by_the_robots_next():
    clock = Clock()
    front, worker = _front(clock, window=0.03)
    p1, _ = front.port("r1"), front.port("r2")
    _ready(front)
    assert p1.submit(_req(1)) and p1.busy
    clock.t += 0.01
    front.collect()
    # (its RequestTracker abandoned request 1, e.g. on a new instruction, and asks again)
    assert p1.can_submit() and p1.submit(_req(2))
    for _ in range(3):
        front.send_due()
        clock.t = round(clock.t + DT, 9)
        front.collect()
    # One request went, the new one, within the window counted from the first.
    assert [[i.request_id for i in b.items] for b in worker.submitted] == [[2]]
    assert front.max_wait <= 0.03 + 1e-9
    assert not p1.can_submit()  # in the worker now: one request per robot there


def test_robots_left_over_by_max_batch_lead_the_next_batch():
    clock = Clock()
    front, worker = _front(clock, window=0.0, max_batch=2)
    ports = [front.port(f"r{i}") for i in range(3)]
    _ready(front)
    served = []
    for rnd in range(30):
        for i, p in enumerate(ports):
            if p.can_submit():
                p.submit(_req(100 * rnd + i))
        front.send_due()
        served.append([item.request_id % 100 for item in worker.submitted[-1].items])
        clock.t += 0.05
        front.collect()
        for p in ports:
            p.poll()
    # FIFO: round robin over the three robots, two per batch.
    assert served[:3] == [[0, 1], [2, 0], [1, 2]], served[:3]
    counts = [sum(i in s for s in served) for i in range(3)]
    assert max(counts) - min(counts) <= 1, counts


@pytest.mark.parametrize("max_batch", [1, 2])
def test_no_robot_starves_when_every_robot_always_asks(max_batch):
    # Every robot asks again as soon as it has its chunk (trigger_remaining above the
    # horizon), inference takes 0.1 s, and a batch holds fewer than the three robots.
    fleet = Fleet(3, trigger_remaining=40, latency=0.1, max_batch=max_batch)
    for r in fleet.robots:
        fleet.instruct(r, f"task of {r.name}")
    fleet.run(6.0)
    names = {r.ctl.episode.instruction: i for i, r in enumerate(fleet.robots)}
    batches = [[names[item.instruction] for item in b.items] for b in fleet.batches()]
    assert len(batches) >= 40 and all(len(b) == max_batch for b in batches)
    served = [i for b in batches for i in b]
    counts = [served.count(i) for i in range(3)]
    assert max(counts) - min(counts) <= 1, counts
    # Round robin: any three requests in a row are the three robots'.
    for k in range(len(served) - 2):
        assert sorted(served[k:k + 3]) == [0, 1, 2], served
    for r in fleet.robots:
        assert len(r.chunks) >= 10, r.name


@pytest.mark.parametrize("how", ["estop", "stale_cameras"])
def test_a_robot_that_drops_out_leaves_the_others_untouched(how):
    runs = {}
    for with_b in (False, True):
        fleet = Fleet(2, window=0.005)
        a, b = fleet.robots
        fleet.instruct(a, "wave the waist")
        fleet.instruct(b, "stack the cups")
        if with_b:
            if how == "estop":
                b.ctl.on_estop(True, 0.0)
            else:
                b.cameras = False
        else:
            b.ctl.on_instruction(b"", 0.0)  # idle: not asking either
        fleet.run(4.0)
        assert not b.chunks and a.ctl.mode(fleet.clock.t) == Mode.RUNNING
        assert all(len(x.items) == 1 for x in fleet.batches())
        assert b.ctl.mode(fleet.clock.t) == (Mode.ESTOP if how == "estop" and with_b else
                                             Mode.HOLDING if with_b else Mode.IDLE)
        runs[with_b] = [(t, c.stamp) for t, c in a.chunks]
    # Robot a's chunks: the same times, from the same observations, as beside an idle robot.
    assert runs[True] == runs[False] and len(runs[True]) >= 4


class NanForSomeRobots:
    """Policy.infer_batch's contract with the scripted wave policy: per-item results, a NaN
    chunk comes back as NonFiniteActionError in its slot. NaN for instructions with 'nan'."""

    def __init__(self) -> None:
        self.wave = ScriptedPolicy(DESC.action_layout.dim)
        self.batch_sizes = []

    def infer(self, observation, instruction, prefix=None):
        return self.infer_batch([observation], [instruction], [prefix])[0]

    def infer_batch(self, observations, instructions, prefixes):
        from xr1_policy_node.model.policy import NonFiniteActionError

        self.batch_sizes.append(len(observations))
        return [NonFiniteActionError("model output has NaN/inf; chunk withheld")
                if "nan" in text else self.wave.infer(obs, text, prefix)
                for obs, text, prefix in zip(observations, instructions, prefixes, strict=True)]


def test_a_nan_item_faults_only_its_own_robot():
    policy = NanForSomeRobots()
    fleet = Fleet(2, runner_policy=policy)
    a, b = fleet.robots
    fleet.instruct(a, "wave the waist")
    fleet.instruct(b, "wave but nan")
    fleet.run(1.0)
    t_fault = fleet.clock.t
    fleet.run(3.0)
    assert 2 in policy.batch_sizes  # the NaN came out of a shared batch
    now = fleet.clock.t
    assert b.ctl.mode(now) == Mode.HOLDING and "model_nan" in b.ctl.faults(now)
    assert not b.chunks
    assert a.ctl.mode(now) == Mode.RUNNING and a.ctl.faults(now) == []
    assert sum(t > t_fault for t, _ in a.chunks) >= 3  # a's chunks keep flowing
    # b holds (latched) and asks no more: later batches are a's alone.
    assert all(len(x.items) == 1 for x in fleet.batches()[-3:])
    # A new instruction is a new try for b: its chunks flow, a's too.
    fleet.instruct(b, "wave the waist too")
    fleet.run(2.0)
    assert b.chunks and b.ctl.mode(fleet.clock.t) == Mode.RUNNING


class RefusesBadItems(NanForSomeRobots):
    """Policy.infer_batch validates every item first and refuses the batch (ValueError)."""

    def infer(self, observation, instruction, prefix=None):
        if instruction == "bad":
            raise ValueError("instruction is bad")
        return self.wave.infer(observation, instruction, prefix)

    def infer_batch(self, observations, instructions, prefixes):
        if "bad" in instructions:
            raise ValueError(f"batch item {instructions.index('bad')}: instruction is bad")
        return super().infer_batch(observations, instructions, prefixes)


def test_job_runner_serves_a_refused_batch_one_by_one_so_only_the_bad_item_faults():
    runner = JobRunner(SPEC)
    runner._policy = RefusesBadItems()
    reqs = [_req(1), _req(2), _req(3)]
    reqs[1] = InferRequest(2, 1, 0.0, reqs[1].q, reqs[1].images, "bad", reqs[1].q,
                           solve_ik=False)
    res = runner.infer_batch(reqs)
    assert [r.request_id for r in res] == [1, 2, 3]
    assert [r.error for r in res] == ["", "model_error", ""]
    assert "instruction is bad" in res[1].detail
    assert res[0].actions.shape == (30, DESC.action_layout.dim)
    # A good batch is one model pass; the one-item batch is infer (the prefix cache path).
    runner._policy.batch_sizes.clear()
    assert all(not r.error for r in runner.infer_batch([_req(1), _req(3)]))
    assert runner._policy.batch_sizes == [2]


def test_a_worker_fault_reaches_every_robot_and_pending_requests_are_dropped():
    clock = Clock()
    front, worker = _front(clock, latency=100.0, window=0.0)
    p1, p2 = front.port("r1"), front.port("r2")
    _ready(front)
    assert p1.submit(_req(1)) and p2.submit(_req(2))
    front.send_due()
    gen = p1.generation
    clock.t = 11.0  # past inference_timeout_s (10 s) of the whole batch
    front.collect()
    for p in (p1, p2):
        assert p.fault == "inference_timeout" and p.generation == gen + 1
        assert not p.busy and p.poll() is None


def test_process_worker_serves_a_batch_with_one_image_block_per_robot():
    from xr1_policy_node.runtime.jobs import BatchResult
    from xr1_policy_node.runtime.worker import ProcessWorker

    w = ProcessWorker(SPEC, CAMERA_KEYS, (32, 32), slots=2)
    try:
        deadline = time.monotonic() + 60
        while w.state != "ready":
            assert time.monotonic() < deadline and w.state == "starting", w.error
            w.poll()
            time.sleep(0.02)
        reqs = []
        for i in range(2):
            q = DESC.home.copy()
            q[DESC.index("waist_yaw")] += 0.1 * (i + 1)
            images = {k: np.full((32, 32, 3), 10 * i, np.uint8) for k in CAMERA_KEYS}
            prefix = np.zeros((3, DESC.action_layout.dim), np.float32) if i else None
            reqs.append(InferRequest(7 + i, 1, 0.5, q, images, f"robot {i}", q,
                                     prefix_actions=prefix, prefix_reference_q=q if i else None,
                                     solve_ik=False))
        with pytest.raises(ValueError, match="image slots"):
            w.submit(BatchRequest(tuple(reqs * 2)))  # more robots than image blocks
        assert w.submit(BatchRequest(tuple(reqs)))
        res = None
        while res is None:
            assert time.monotonic() < deadline
            res = w.poll()
            time.sleep(0.01)
        assert isinstance(res, BatchResult) and [r.request_id for r in res.results] == [7, 8]
        for r, req in zip(res.results, reqs, strict=True):
            assert not r.error and r.actions.shape == (30, DESC.action_layout.dim)
            np.testing.assert_allclose(r.reference_q, req.q)
        assert [r.prefix_length for r in res.results] == [0, 3]
        # The single-robot path of the same worker is unchanged.
        assert w.submit(reqs[0])
        one = None
        while one is None:
            assert time.monotonic() < deadline
            one = w.poll()
            time.sleep(0.01)
        assert one.request_id == 7 and not one.error
    finally:
        w.close()
