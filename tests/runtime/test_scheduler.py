"""ChunkScheduler: timestamp alignment, expiry, splicing, prefix freeze, clock scaling."""

import numpy as np

from xr1_policy_node.runtime.chunk import Chunk
from xr1_policy_node.runtime.scheduler import ChunkClock, ChunkScheduler

DT = 1 / 30


def _chunk(stamp, h=30, n=2, start=0.0, cid=1):
    pos = start + np.arange(h)[:, None] * np.ones((1, n)) * 0.01
    return Chunk(chunk_id=cid, episode_id=1, stamp=stamp, step_dt=DT, positions=pos,
                 base_twist=np.zeros((h, 3)), actions=np.zeros((h, 19), np.float32),
                 reference_q=np.zeros(n))


def _run(s, t0, t1, dt=0.01):
    t = t0
    out = []
    while t < t1 - 1e-12:
        t += dt
        s.tick(t)
        wp = s.next_waypoint()
        if wp is not None:
            out.append(wp.index)
    return out


def test_clock_interpolates_and_scales():
    c = ChunkClock()
    c.advance(0.0)
    c.advance(1.0)
    c.scale = 0.5
    c.advance(2.0)
    assert c.value() == 1.5
    assert c.at(0.5) == 0.5 and c.at(1.5) == 1.25
    assert c.at(-1.0) == -1.0  # before the history: real time


def test_indices_advance_at_chunk_rate():
    s = ChunkScheduler()
    s.tick(0.0)
    assert s.accept(_chunk(0.0), 0.0)
    idx = _run(s, 0.0, 0.5)
    assert idx == list(range(0, 16))  # 0.5 s at 30 Hz: actions 0..15 commanded
    assert s.remaining() == 30 - 1 - 15


def test_late_chunk_drops_expired_actions():
    s = ChunkScheduler()
    _run(s, -0.01, 0.2)
    assert s.accept(_chunk(0.0), 0.2)  # 0.2 s old: 6 actions have passed
    assert s.actions_dropped == 6
    wp = s.next_waypoint()
    assert wp.index == 6 and np.allclose(wp.position, 0.06)


def test_fully_expired_chunk_is_dropped():
    s = ChunkScheduler()
    _run(s, -0.01, 2.0)
    assert not s.accept(_chunk(0.0), 2.0)
    assert s.chunks_dropped == 1 and s.chunk is None


def test_splice_continues_at_aligned_index():
    s = ChunkScheduler()
    s.tick(0.0)
    s.accept(_chunk(0.0), 0.0)
    _run(s, 0.0, 0.7)
    new = _chunk(0.6, start=5.0, cid=2)
    assert s.accept(new, 0.7)
    wp = s.next_waypoint()
    assert wp.index == 3 and s.chunk.chunk_id == 2  # 0.1 s after its stamp


def test_prefix_freeze_holds_at_end_of_committed_actions():
    s = ChunkScheduler()
    s.tick(0.0)
    s.accept(_chunk(0.0), 0.0)
    _run(s, 0.0, 0.5)
    actions, ref, first, end = s.committed(0.5, max_steps=3)
    assert first == 15 and len(actions) == 3
    s.freeze(end)
    idx = _run(s, 0.5, 1.5)  # the next chunk is very late
    assert max(idx) == 17 and s.frozen()  # never beyond the committed prefix (15, 16, 17)
    stop = s.stop_waypoint()
    assert stop.index == 17 and np.all(stop.velocity == 0)
    # The late chunk from the observation at 0.5 resumes at its last prefix action (the same
    # target as the old 17), nothing of it expired beyond the prefix.
    s.unfreeze()
    assert s.accept(_chunk(0.5, cid=2), 1.5)
    assert s.next_waypoint().index == 2 and s.actions_dropped == 2
    assert _run(s, 1.5, 1.55)[0] == 3


def test_slowed_clock_stretches_waypoints():
    s = ChunkScheduler()
    s.tick(0.0)
    s.clock.scale = 0.5
    s.accept(_chunk(0.0), 0.0)
    idx = _run(s, 0.0, 0.5)
    assert max(idx) == 7  # half speed
    wp = s.stop_waypoint()
    assert wp is not None
    s2 = ChunkScheduler()
    s2.tick(0.0)
    s2.clock.scale = 0.5
    s2.accept(_chunk(0.0), 0.0)
    s2.tick(0.01)
    w = s2.next_waypoint()
    assert abs(w.min_duration - 2 * DT) < 1e-9
    assert np.allclose(w.velocity, 0.01 / DT * 0.5)  # velocity scaled with the clock


def test_final_waypoint_comes_to_rest():
    s = ChunkScheduler()
    s.tick(0.0)
    s.accept(_chunk(0.0, h=3), 0.0)
    _run(s, 0.0, 0.2)
    assert s.remaining() == 0
    s2 = ChunkScheduler()
    s2.tick(0.0)
    s2.accept(_chunk(0.0, h=3), 0.0)
    wps = []
    t = 0.0
    for _ in range(20):
        t += 0.01
        s2.tick(t)
        if (w := s2.next_waypoint()) is not None:
            wps.append(w)
    assert wps[-1].final and np.all(wps[-1].velocity == 0)


def test_a_partial_plan_runs_to_its_last_step_then_resumes_when_the_rest_arrives():
    full = _chunk(0.0)
    part = Chunk(**{**full.__dict__, "positions": full.positions[:8]})
    s = ChunkScheduler()
    s.tick(0.0)
    assert s.accept(part, 0.0)
    idx = _run(s, 0.0, 0.5)  # 15 steps due, 8 planned
    assert max(idx) == 7
    stop = s.stop_waypoint()
    assert stop.index == 7 and np.all(stop.velocity == 0)
    assert not s.complete_plan(99, full.positions[8:], 0)  # another chunk's rest: ignored
    assert s.complete_plan(1, full.positions[8:], 2)
    assert s.chunk.planned_steps == 30 and s.chunk.clamps == 2
    idx = _run(s, 0.5, 0.6)
    assert idx and idx[0] == 15 and np.allclose(s.chunk.positions, full.positions)
