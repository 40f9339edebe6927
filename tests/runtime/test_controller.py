"""Controller (no ROS): a scripted policy, real kinematics, a perfect robot, on a fake clock.

The loop ticks at 100 Hz of fake time with a synchronous worker that answers after a set
latency (xr1_policy_node.runtime.inline_worker), feeding back each command as the next joint
state, as a position-controlled robot would: nothing sleeps, and machine load cannot change
the outcome.
One test keeps the real process worker (a killed child) and runs in real time.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML
from xr1_policy_node.runtime.camera_feed import FrameError, FrameStore
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.controller import Controller
from xr1_policy_node.runtime.inline_worker import InlineFeedWorker, InlineWorker
from xr1_policy_node.runtime.jobs import InferRequest, PolicySpec
from xr1_policy_node.runtime.modes import Mode
from xr1_policy_node.runtime.motion import MotionStage
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.supervisor import WorkerSupervisor
from xr1_policy_node.runtime.worker import ProcessWorker, ThreadWorker

ROOT = Path(__file__).resolve().parents[2]
DESC = RobotDescription.load(ROBOT_YAML)
LIM = DESC.limits.select(list(DESC.position_joints))
PIDX = DESC.indices(DESC.position_joints)
IMG = np.zeros((32, 32, 3), np.uint8)
CHECKPOINT = ROOT / "checkpoints/xr1-small-full"  # the served default


class Rig:
    """Controller + worker + a robot that reaches every command exactly.

    worker "inline" (default): fake time, answers after `latency` + inference_extra_delay_s;
    "inline_feed": the same, keeping the camera frames itself (cameras_in_worker);
    "thread" / "process": the real workers, in real time."""

    def __init__(self, scripted="wave", worker="inline", latency=0.04, checkpoint="",
                 **cfg_changes) -> None:
        self.fake = worker in ("inline", "inline_feed")
        scripted = "" if checkpoint else scripted
        self.cfg = NodeConfig(scripted_policy=scripted, checkpoint=checkpoint, image_width=32,
                              image_height=32, worker="thread" if self.fake else worker,
                              **cfg_changes)
        spec = PolicySpec(robot_description=str(ROBOT_YAML), scripted=scripted,
                          checkpoint=checkpoint,
                          extra_delay_s=0.0 if self.fake else self.cfg.inference_extra_delay_s)
        delay = latency + self.cfg.inference_extra_delay_s
        self.feed: InlineFeedWorker | None = None
        self.heard: dict[int, float] = {}  # frame seq -> stamp, with the feed worker

        def feed_worker():
            self.feed = InlineFeedWorker(spec, self.now, delay, CAMERA_KEYS, (32, 32))
            return self.feed

        factory = {"inline": lambda: InlineWorker(spec, self.now, delay),
                   "inline_feed": feed_worker,
                   "thread": lambda: ThreadWorker(spec),
                   "process": lambda: ProcessWorker(spec, CAMERA_KEYS, (32, 32))}[worker]
        self.t = 0.0  # fake time
        self.t0 = time.perf_counter()
        self.sup = WorkerSupervisor(factory, self.cfg.inference_timeout_s, 120.0)
        self.ctl = Controller(self.cfg, MotionStage(DESC, self.cfg.control_dt), self.sup)
        self.q = DESC.home.copy()
        self.cameras = set(CAMERA_KEYS)
        self.log: list = []  # (t, command)
        self.tick_count = 0
        deadline = time.monotonic() + 120
        while not self.sup.ready:
            assert time.monotonic() < deadline, f"worker not ready: {self.sup.fault}"
            self.sup.poll()
            time.sleep(0.05)

    def now(self) -> float:
        return self.t if self.fake else time.perf_counter() - self.t0

    def restart_clock(self) -> None:
        """The sim restarted: its clock is back at 0."""
        self.t, self.t0 = 0.0, time.perf_counter()

    def run(self, seconds: float, until=None) -> None:
        end = self.now() + seconds
        while self.now() < end - 1e-9:
            t = self.now()
            self.ctl.on_joint_state(self.q, t, t)
            if self.tick_count % 3 == 0:
                for k in self.cameras:
                    if self.feed is not None:
                        self.heard[self.feed.hear(k, IMG, t)] = t
                    else:
                        self.ctl.on_image(k, IMG, t, t)
            cmd = self.ctl.tick(t)
            self.tick_count += 1
            if cmd is not None:
                self.q = cmd.positions.copy()
                self.log.append((t, cmd))
            if until is not None and until(self):
                return
            if self.fake:
                self.t = round(self.t + self.cfg.control_dt, 9)
            else:
                time.sleep(max(0.0, self.cfg.control_dt - (self.now() - t)))

    def mode(self) -> Mode:
        return self.ctl.mode(self.now())

    def close(self) -> None:
        self.sup.close()


@pytest.fixture
def rig_factory():
    rigs = []

    def make(**kw) -> Rig:
        r = Rig(**kw)
        rigs.append(r)
        return r

    yield make
    for r in rigs:
        r.close()


def _check_continuous(log, dt=0.01):
    pos = np.array([c.positions[PIDX] for _, c in log])
    vel = np.array([c.velocities[PIDX] for _, c in log])
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
    assert np.all(np.abs(vel) <= LIM.vel * 1.001)
    # Control periods between commands (a late tick advances the motion by several):
    # position steps within the velocity limit, velocity steps within the acceleration
    # limit (ruckig's), at every splice.
    t = np.array([t for t, _ in log])
    k = np.clip(np.round(np.diff(t) / dt), 1, 5)[:, None]
    assert np.all(np.abs(np.diff(pos, axis=0)) <= LIM.vel * dt * k * 1.05 + 1e-9)
    assert np.all(np.abs(np.diff(vel, axis=0)) <= LIM.acc * dt * k * 1.05 + 1e-9)


def test_waits_for_instruction_then_runs_chunks_continuously(rig_factory):
    rig = rig_factory()
    rig.run(0.3)
    assert rig.mode() == Mode.IDLE and rig.ctl.status(rig.now()).chunks_received == 0
    assert rig.ctl.on_instruction(b"wave the waist", rig.now()).startswith("episode 1")
    rig.run(4.0)
    s = rig.ctl.status(rig.now())
    assert s.mode == Mode.RUNNING and s.chunks_received >= 4, s
    assert s.faults == ()
    moved = np.ptp([c.positions[DESC.index("waist_yaw")] for _, c in rig.log])
    assert moved > 0.05
    _check_continuous(rig.log)


def test_late_chunks_splice_continuously_and_degrade(rig_factory):
    # 0.35 s per inference: beyond the 6-step (0.2 s) prefix budget.
    rig = rig_factory(inference_extra_delay_s=0.35)
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(6.0)
    s = rig.ctl.status(rig.now())
    assert "latency_over_budget" in s.faults
    assert s.mode == Mode.DEGRADED and 0.3 <= s.chunk_clock_scale < 1.0
    assert s.chunks_received >= 4 and s.actions_dropped > 0
    _check_continuous(rig.log)


def test_no_prefix_mode_hands_over_nothing_and_budgets_to_the_trigger(rig_factory):
    # max_prefix_steps 0: no committed actions go to the model; 0.25 s of latency is beyond a
    # 6-step prefix (0.2 s) but within the 10 actions left at the trigger (0.33 s).
    rig = rig_factory(max_prefix_steps=0, inference_extra_delay_s=0.25)
    sent = []
    submit = rig.sup.submit

    def spy(req):
        sent.append(getattr(req, "prefix_actions", None))
        return submit(req)

    rig.sup.submit = spy
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(5.0)
    s = rig.ctl.status(rig.now())
    assert len(sent) >= 4 and all(p is None for p in sent)
    assert s.chunks_received >= 4 and "latency_over_budget" not in s.faults
    assert s.mode == Mode.RUNNING and s.chunk_clock_scale == 1.0
    _check_continuous(rig.log)
    with pytest.raises(ValueError, match="max_prefix_steps"):
        NodeConfig(max_prefix_steps=-1)


def test_hold_policy_stops_at_end_of_committed_prefix(rig_factory):
    rig = rig_factory(inference_extra_delay_s=0.35, degrade_policy="hold")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(5.0)
    s = rig.ctl.status(rig.now())
    assert s.mode in (Mode.DEGRADED, Mode.RUNNING) and s.chunk_clock_scale == 1.0
    assert "latency_over_budget" in s.faults
    _check_continuous(rig.log)


def test_estop_stops_within_one_tick_and_latches(rig_factory):
    rig = rig_factory()
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(3.0)
    cmd = rig.ctl.on_estop(True, rig.now())
    assert cmd is not None and cmd.hold
    assert np.all(cmd.velocities == 0) and np.all(cmd.base_twist == 0)
    n = len(rig.log)
    rig.run(1.0)
    after = rig.log[n:]
    assert after and all(np.array_equal(c.positions, cmd.positions) for _, c in after)
    assert rig.mode() == Mode.ESTOP and "estop" in rig.ctl.faults(rig.now())
    rig.ctl.on_estop(True, rig.now())  # repeated: still latched, same hold
    rig.ctl.on_estop(False, rig.now())
    rig.run(3.0, until=lambda r: r.mode() == Mode.RUNNING)
    assert rig.mode() == Mode.RUNNING


@pytest.mark.parametrize("worker", ["inline", "inline_feed"])
def test_camera_drop_holds_within_staleness_and_recovers(rig_factory, worker):
    rig = rig_factory(worker=worker)
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(3.0)
    t_drop = rig.now()
    rig.cameras.discard("ego")
    rig.run(2.0, until=lambda r: r.mode() == Mode.HOLDING)
    assert rig.mode() == Mode.HOLDING
    assert rig.now() - t_drop <= rig.cfg.camera_staleness_s + 0.2
    assert "stale:ego" in rig.ctl.faults(rig.now())
    rig.run(1.5)
    last = rig.log[-20:]
    assert all(np.all(c.base_twist == 0) and c.hold for _, c in last)
    assert np.abs(last[-1][1].velocities).max() < 1e-3  # came to rest
    rig.cameras.add("ego")
    rig.run(3.0, until=lambda r: r.mode() == Mode.RUNNING)
    assert rig.mode() == Mode.RUNNING


def test_nan_from_policy_holds_with_fault(rig_factory):
    rig = rig_factory(scripted="nan_after:3")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(5.0, until=lambda r: r.mode() == Mode.HOLDING)
    assert rig.mode() == Mode.HOLDING
    assert "model_nan" in rig.ctl.faults(rig.now())
    rig.run(1.0)
    assert all(np.all(np.isfinite(c.positions)) for _, c in rig.log)
    _check_continuous(rig.log)


def test_a_model_fault_clears_on_a_new_instruction_or_a_reset(rig_factory):
    """One NaN chunk holds the robot (latched: no retry while holding); a new instruction, or
    an operator's reset, clears it and inference is retried."""
    rig = rig_factory(scripted="nan_once:3")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(5.0, until=lambda r: r.mode() == Mode.HOLDING)
    assert "model_nan" in rig.ctl.faults(rig.now())
    rig.run(1.0)
    assert rig.mode() == Mode.HOLDING  # latched until someone acts
    rig.ctl.on_instruction(b"wave again", rig.now())
    assert "model_nan" not in rig.ctl.faults(rig.now())
    rig.run(5.0, until=lambda r: r.mode() == Mode.RUNNING)
    assert rig.mode() == Mode.RUNNING
    _check_continuous(rig.log)


def test_reset_faults_retries_inference(rig_factory):
    rig = rig_factory(scripted="nan_once:2")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(5.0, until=lambda r: r.mode() == Mode.HOLDING)
    assert rig.ctl.reset_faults(rig.now()) == ["model_nan"]
    assert rig.ctl.reset_faults(rig.now()) == []
    rig.run(5.0, until=lambda r: r.mode() == Mode.RUNNING)
    assert rig.mode() == Mode.RUNNING and rig.ctl.episode.instruction == "wave"
    assert all(np.all(np.isfinite(c.positions)) for _, c in rig.log)


def test_policy_exception_holds_with_fault(rig_factory):
    rig = rig_factory(scripted="raise_after:1")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(3.0, until=lambda r: "model_error" in r.ctl.faults(r.now()))
    assert rig.mode() == Mode.HOLDING
    assert "scripted failure" in rig.ctl.status(rig.now()).fault_details["model_error"]


def test_new_instruction_new_episode_after_smooth_stop(rig_factory):
    rig = rig_factory()
    rig.ctl.on_instruction(b"first", rig.now())
    rig.run(3.0)
    rig.ctl.on_instruction(b"second", rig.now())
    s = rig.ctl.status(rig.now())
    assert s.episode_id == 2 and s.instruction == "second" and s.chunk_id == 0
    rig.run(3.0, until=lambda r: r.mode() == Mode.RUNNING)
    assert rig.mode() == Mode.RUNNING
    _check_continuous(rig.log)


def _wave_away_from_home(rig) -> np.ndarray:
    """Start an episode and run until the wave is well away from home; the posture there."""
    rig.ctl.on_instruction(b"first", rig.now())
    # The wave swings through home too: run until it is well away (on a loaded machine the
    # worker may start late, so no fixed duration is far enough).
    rig.run(20.0, until=lambda r: np.abs(r.q[PIDX] - DESC.home[PIDX]).max() > 0.15)
    ended = rig.q.copy()
    assert np.abs(ended[PIDX] - DESC.home[PIDX]).max() > 0.1, "the wave should leave home"
    return ended


def test_new_episode_after_a_sim_reset_starts_from_where_the_robot_is(rig_factory):
    # A sim reset teleports the robot home with no gap in joint_states; holding the old
    # command would drive it straight back to where the last episode ended.
    rig = rig_factory()
    ended = _wave_away_from_home(rig)
    rig.q = DESC.home.copy()  # the reset, then the bridge's instruction
    rig.ctl.on_instruction(b"second", rig.now())
    n = len(rig.log)
    rig.run(0.3)
    first = rig.log[n][1].positions  # the commands after the reset start at home
    assert np.abs(first[PIDX] - DESC.home[PIDX]).max() < 0.02
    assert np.abs(first[PIDX] - ended[PIDX]).max() > 0.1


def test_after_the_clock_jumps_back_no_command_goes_to_the_old_pose(rig_factory):
    # A restarted sim: its clock starts again at 0 and the robot is home. The node used to
    # hold its last command for a tick after noticing the jump, and the robot moved back
    # toward where the last episode ended; the next episode's first observation then showed
    # that arm "already moving", and the policy picked it whatever the instruction said.
    rig = rig_factory()
    _wave_away_from_home(rig)
    rig.restart_clock()  # the sim restarts: its clock is back at 0 ...
    rig.q = DESC.home.copy()  # ... and the robot is home
    n = len(rig.log)
    rig.run(0.3)
    assert len(rig.log) > n, "the node never commanded again after the jump"
    assert "time_jump" in rig.ctl.faults(rig.now())
    first = rig.log[n][1]  # the first command after the jump holds home, at rest ...
    assert np.abs(first.positions[PIDX] - DESC.home[PIDX]).max() < 1e-6
    assert np.abs(first.velocities[PIDX]).max() < 1e-6
    _check_continuous(rig.log[n:])  # ... and the motion goes on smoothly from there


def test_empty_instruction_pauses_and_bad_ones_are_rejected(rig_factory):
    rig = rig_factory()
    rig.ctl.on_instruction(b"go", rig.now())
    rig.run(2.0)
    assert "rejected" in rig.ctl.on_instruction(b"x" * 100_000, rig.now())
    assert "rejected" in rig.ctl.on_instruction(b"\xff\xfe", rig.now())
    faults = rig.ctl.faults(rig.now())
    assert "instruction_too_long" in faults and "instruction_bad_utf8" in faults
    assert rig.ctl.status(rig.now()).episode_id == 1  # the episode went on
    rig.ctl.on_instruction(b"", rig.now())
    rig.run(1.5)
    assert rig.mode() == Mode.IDLE
    assert np.abs(rig.log[-1][1].velocities).max() < 1e-3
    _check_continuous(rig.log)


def test_dry_run_computes_but_counts_nothing_published(rig_factory):
    rig = rig_factory(dry_run=True)
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(2.0)
    s = rig.ctl.status(rig.now())
    assert s.dry_run and s.commands_published == 0 and s.chunks_received >= 2
    assert len(rig.log) > 100  # commands are still computed (the node does not send them)


def test_process_worker_survives_a_killed_child(rig_factory):
    rig = rig_factory(worker="process")
    rig.ctl.on_instruction(b"wave", rig.now())
    executing = (Mode.RUNNING, Mode.DEGRADED)  # real time: a loaded machine makes chunks late
    rig.run(2.0)
    assert rig.mode() in executing
    os.kill(rig.sup.worker.pid, 9)
    rig.run(3.0, until=lambda r: r.mode() == Mode.HOLDING)
    assert "worker_dead" in rig.ctl.faults(rig.now())
    rig.run(60.0, until=lambda r: r.mode() in executing)
    assert rig.mode() in executing and rig.sup.restarts == 1
    _check_continuous(rig.log)


def test_bad_joint_state_and_images_are_faults_not_crashes(rig_factory):
    rig = rig_factory()
    rig.run(0.2)
    t = rig.now()
    rig.ctl.on_joint_state(np.full(DESC.n, np.nan), t, t)
    rig.ctl.on_image("ego", np.zeros((10, 10, 3), np.uint8), t, t)
    f = rig.ctl.faults(t)
    assert "bad_joint_state" in f and "bad_image:ego" in f


def test_with_the_worker_keeping_the_frames_requests_name_them_and_chunks_run(rig_factory):
    rig = rig_factory(worker="inline_feed")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(3.0)
    assert rig.mode() == Mode.RUNNING
    reqs = [r for r in rig.feed.submitted if isinstance(r, InferRequest)]
    assert len(reqs) >= 5 and rig.ctl.status(rig.now()).chunks_received >= 5
    camera_period = 3 * rig.cfg.control_dt  # the rig's cameras: every third tick
    for r in reqs:  # no image went with any request: the worker had them, named by seq
        assert r.images == {} and set(r.frames) == set(CAMERA_KEYS)
        for seq in r.frames.values():  # the newest frames, matching the request's state
            assert 0.0 <= r.stamp - rig.heard[seq] < camera_period + 1e-9
    _check_continuous(rig.log)


def test_a_frame_lost_in_the_worker_is_an_event_and_the_request_is_sent_again(rig_factory):
    rig = rig_factory(worker="inline_feed")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(2.0)
    received = rig.ctl.status(rig.now()).chunks_received
    n_req = len(rig.feed.submitted)
    rig.feed.store = FrameStore(CAMERA_KEYS, (32, 32, 3))  # every kept frame is gone
    rig.run(0.5, until=lambda r: "frame_lost" in r.ctl.faults(r.now()))
    faults = rig.ctl.faults(rig.now())
    assert "frame_lost" in faults and rig.mode() != Mode.HOLDING
    rig.run(2.0)
    assert rig.mode() == Mode.RUNNING  # never latched: the next frames serve the next request
    assert len(rig.feed.submitted) > n_req + 1
    assert rig.ctl.status(rig.now()).chunks_received > received


def test_a_bad_image_the_worker_heard_is_that_cameras_fault(rig_factory):
    rig = rig_factory(worker="inline_feed")
    rig.run(0.3)
    t = rig.now()
    rig.ctl.on_frames([FrameError("right_wrist", "bad_image:right_wrist", "expected uint8")], t)
    assert "bad_image:right_wrist" in rig.ctl.faults(t)
    rig.run(0.1)  # a good frame of that camera clears the rejection
    assert "bad_image:right_wrist" in rig.ctl.faults(rig.now())  # still shown as an event
    assert rig.ctl.buffer.faults(rig.now()) == []


def test_counters_reach_the_diagnostics_message(rig_factory):
    from builtin_interfaces.msg import Time

    from xr1_msgs_py.diagnostics import diagnostics_msg

    rig = rig_factory()
    t = rig.now()
    rig.ctl.on_bad_input("joint_states", "bad_joint_state", "missing joints", t)
    rig.ctl.on_bad_input("ego", "bad_image:ego", "encoding bgr16", t)
    rig.ctl.on_bad_input("ego", "bad_image:ego", "encoding bgr16", t)
    snap = rig.ctl.status(t)
    assert snap.counters["rejected.bad_image:ego"] == 2
    assert snap.counters["rejected.bad_joint_state"] == 1
    assert snap.counters["smoother_errors"] == 0 and "smoother_underruns" in snap.counters
    values = {kv.key: kv.value for kv in diagnostics_msg(
        snap, "xr1_policy_node", Time(), {"control_deadline_misses": 3}).status[0].values}
    assert values["rejected.bad_image:ego"] == "2" and values["control_deadline_misses"] == "3"
    assert values["smoother_underruns"] == str(snap.counters["smoother_underruns"])


def test_inference_role_runs_no_ik_and_commands_nothing(rig_factory):
    """A split pair's inference node: chunks leave without a joint plan (its executor solves
    IK once), no command is produced, and the prefix still goes with each request."""
    rig = rig_factory(role="inference")
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(3.0)
    assert rig.log == []  # nothing commanded, no motion stage ran
    sent = rig.sup.worker.submitted
    assert len(sent) >= 4 and not any(r.solve_ik for r in sent)
    assert any(r.prefix_actions is not None for r in sent[1:])
    chunks = rig.ctl.take_published()
    assert len(chunks) >= 4 and all(not c.planned for c in chunks)
    assert [c.chunk_id for c in chunks] == list(range(1, len(chunks) + 1))
    assert rig.mode() == Mode.RUNNING and rig.ctl.status(rig.now()).clamps_total == 0


def test_executor_role_solves_received_chunks_and_drops_bad_ones(rig_factory):
    from xr1_policy_node.runtime.chunk import Chunk

    rig = rig_factory(role="executor")
    rig.run(0.2)
    d = DESC.action_layout.dim
    actions = np.zeros((30, d), np.float32)
    actions[:, 17] = np.linspace(0.0, 0.2, 30)  # waist_yaw delta (layout v1)

    def chunk(cid, stamp, layout="1", dim=d):
        # Computed 30 ms after its observation by the inference node.
        return Chunk(chunk_id=cid, episode_id=1, stamp=stamp - 0.05, step_dt=1 / 30,
                     actions=np.zeros((30, dim), np.float32) if dim != d else actions,
                     reference_q=rig.q.copy(), layout_version=layout, inference_latency=0.03)

    rig.ctl.on_chunk(chunk(1, rig.now(), layout="2"), rig.now())
    assert "bad_chunk" in rig.ctl.faults(rig.now())
    rig.ctl.on_chunk(chunk(2, rig.now()), rig.now())
    rig.run(1.2)
    s = rig.ctl.status(rig.now())
    assert s.chunks_received == 2 and s.chunks_dropped == 1 and s.mode == Mode.RUNNING, s
    waist = [c.positions[DESC.index("waist_yaw")] for _, c in rig.log]
    assert max(waist) - waist[0] > 0.1  # the solved chunk drove the waist
    solves = rig.sup.worker.submitted
    assert len(solves) == 1 and type(solves[0]).__name__ == "SolveRequest"
    assert abs(s.latency_stages["transport"][0] - 0.02) < 1e-6  # the hop: 50 ms - 30 ms
    _check_continuous(rig.log)


def test_live_config_reaches_the_inference_loop(rig_factory):
    """`ros2 param set max_prefix_steps 0` while running: the next requests carry no prefix."""
    import dataclasses

    rig = rig_factory()
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(2.0)
    sent = rig.sup.worker.submitted
    assert any(r.prefix_actions is not None for r in sent)
    rig.ctl.apply_config(dataclasses.replace(rig.cfg, max_prefix_steps=0))
    n = len(sent)
    rig.run(2.0)
    assert len(sent) > n + 2 and all(r.prefix_actions is None for r in sent[n:])


def test_latency_trace_accounts_for_the_end_to_end_latency(rig_factory):
    """Per chunk: camera stamp -> frame in the node -> observation sent -> worker -> result
    taken -> first command. On the fake clock every stage is known, and they add up."""
    from xr1_policy_node.runtime.stats import STAGES

    dt = 0.01
    rig = rig_factory(latency=0.05)
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(4.0)
    s = rig.ctl.status(rig.now())
    st = s.latency_stages
    assert tuple(st) == STAGES and all(np.isfinite(p50) for p50, _ in st.values()), st
    assert st["transport"][1] == 0.0  # the rig stamps frames as it delivers them
    assert 0.0 <= st["frame_wait"][0] <= 3 * dt + 1e-9  # a frame every 3 ticks
    assert abs(st["worker"][0] + st["pipe"][0] - 0.05) <= dt + 1e-9  # the worker's latency
    assert 0.0 <= st["to_command"][1] <= dt + 1e-9  # the next waypoint is due at once
    total = sum(p50 for p50, _ in st.values())
    assert abs(total - s.end_to_end_latency_p50) <= 2 * dt, (total, s.end_to_end_latency_p50)


def test_joint_plans_answer_early_and_complete_after(rig_factory):
    """plan_ahead_steps: once a latency estimate exists, the worker answers with the steps due
    within it (+ plan_ahead_steps) and sends the rest after; every accepted chunk ends up with
    its whole plan, and the motion stays continuous."""
    rig = rig_factory(plan_ahead_steps=3)
    rig.ctl.on_instruction(b"wave", rig.now())
    rig.run(1.0)
    sent = rig.sup.worker.submitted
    assert sent[0].plan_first == 0  # no estimate yet: the whole plan first
    rig.run(3.0)
    firsts = [r.plan_first for r in sent[1:]]
    assert firsts and all(0 < k < 30 for k in firsts), firsts
    ch = rig.ctl.scheduler.chunk
    assert ch.planned_steps == ch.horizon == 30
    assert rig.mode() == Mode.RUNNING
    _check_continuous(rig.log)


def test_job_runner_plan_in_two_parts_equals_the_whole_plan():
    from xr1_policy_node.runtime.jobs import InferRequest, JobRunner

    runner = JobRunner(PolicySpec(robot_description=str(ROBOT_YAML), scripted="still"))
    q = DESC.home.copy()
    req = InferRequest(1, 1, 0.0, q, {k: IMG for k in CAMERA_KEYS}, "wave", q)
    whole = runner.infer(req)
    assert whole.complete and runner.finish() is None
    first = runner.infer(InferRequest(2, 1, 0.0, q, {k: IMG for k in CAMERA_KEYS}, "wave", q,
                                      plan_first=7))
    rest = runner.finish()
    assert not first.complete and len(first.positions) == 7
    assert rest.complete and rest.first_row == 7 and rest.request_id == 2
    assert np.allclose(np.concatenate([first.positions, rest.positions]), whole.positions)
    assert runner.finish() is None


@pytest.mark.parametrize("instruction", ["put the blue cube in the bin",  # not in the scene
                                         "put the cube in the bin",  # no colour
                                         "dance"])  # no task the policy knows
def test_instructions_naming_no_scene_cube_command_nothing_out_of_limits(rig_factory,
                                                                         instruction):
    """#15's bad input: the trained checkpoint, served, with an instruction naming a colour
    that is not in the scene, none, or no task. Whatever the policy then does, every command
    is finite, within the position and velocity limits and continuous; the node keeps
    running (no fault: such an instruction is valid input, the policy's answer bounded)."""
    rig = rig_factory(checkpoint=str(CHECKPOINT), latency=0.15)
    rig.ctl.on_instruction(instruction.encode(), rig.now())
    rig.run(4.0)
    assert rig.ctl.status(rig.now()).chunks_received >= 3
    assert len(rig.log) > 300
    _check_continuous(rig.log)
    pos = np.array([c.positions[PIDX] for _, c in rig.log])
    assert np.all(pos >= LIM.lower - 1e-9) and np.all(pos <= LIM.upper + 1e-9)
    assert rig.mode() in (Mode.RUNNING, Mode.DEGRADED), rig.ctl.faults(rig.now())
