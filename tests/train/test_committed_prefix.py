"""The executing chunk at each demo frame (data/committed.py) and how training shows it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from xr1_policy_node.data.committed import executing_continuations
from xr1_policy_node.data.reader import DEFAULT_ROBOT, ReaderOptions, read_episode
from xr1_policy_node.kinematics.codec import ActionCodec, ChunkTargets
from xr1_policy_node.kinematics.description import RobotDescription
from xr1_policy_node.model.train import ease_onto_label

DESC = RobotDescription.load(DEFAULT_ROBOT)
CODEC = ActionCodec(DESC)
H, DT, FRAME_DT = 30, 1.0 / 30.0, 1.0 / 15.0
ARM = next(iter(DESC.arms))
SHOULDER = DESC.index(DESC.arms[ARM].joints[0])


def _path(t: np.ndarray) -> np.ndarray:
    """A fixed EE path in the base frame: (len(t), 4, 4), 5 cm/s along x from the home pose."""
    home = CODEC.model.ee_poses(DESC.home)[ARM]
    out = np.repeat(home[None], len(t), 0)
    out[:, 0, 3] += 0.05 * t
    return out


def _off_path(t: np.ndarray) -> np.ndarray:
    out = _path(t)
    out[:, 1, 3] += 0.02
    return out


def _chunks(frames: int, refs: np.ndarray, path=_path) -> tuple[np.ndarray, np.ndarray]:
    """The chunk planned at each frame along `path`, relative to that frame's reference q."""
    stamps = np.arange(frames) * FRAME_DT
    acts = []
    for k, t in enumerate(stamps):
        ee = CODEC.model.ee_poses(refs[k])
        ee[ARM] = path(t + DT * np.arange(1, H + 1))
        targets = ChunkTargets(H, ee={a: (v if a == ARM else np.repeat(v[None], H, 0))
                                      for a, v in ee.items()},
                               gripper={a: np.zeros(H) for a in DESC.arms},
                               base_twist=np.zeros((H, 3)))
        acts.append(CODEC.encode(targets, refs[k]))
    return stamps, np.stack(acts).astype(np.float32)


def _refs(frames: int) -> np.ndarray:
    """Reference states that differ frame to frame (the robot lags and wanders)."""
    refs = np.repeat(DESC.home[None], frames, 0).astype(np.float64)
    refs[:, SHOULDER] += 0.01 * np.sin(np.arange(frames))
    return refs


def _ee_pos(actions: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return CODEC.decode(actions, ref).ee[ARM][:, :3, 3]


def test_a_consistent_plan_continues_into_the_next_frames_chunks() -> None:
    """Chunks planned along one path: what is executing at frame f is that path from f's
    stamp on, re-expressed relative to f's own state (so it equals f's own chunk)."""
    frames = 12
    refs = _refs(frames)
    stamps, acts = _chunks(frames, refs)
    got = executing_continuations(np.arange(frames), stamps, acts, refs, CODEC, 5, DT)
    assert got.shape == acts.shape
    assert np.isnan(got[0]).all()  # nothing ran before the first frame
    for f in range(1, frames):
        ran = H - 2 * (f - (f - 1) // 5 * 5)  # steps before the executing chunk's end
        np.testing.assert_allclose(got[f, :ran], acts[f, :ran], atol=1e-5)  # the same path


def test_the_executing_chunk_is_the_last_executed_one_not_the_frames_own() -> None:
    """Only frames 0, 5, 10 are executed: frames 1-5 show chunk 0 from their stamp on,
    6-10 chunk 5, 11 chunk 10; a chunk off the path shows up exactly where it ran."""
    frames = 12
    refs = _refs(frames)
    stamps, acts = _chunks(frames, refs)
    on_path = acts.copy()
    acts[5] = _chunks(frames, refs, _off_path)[1][5]  # chunk 5 planned 2 cm off the path
    got = executing_continuations(np.arange(frames), stamps, acts, refs, CODEC, 5, DT)
    want5 = _ee_pos(acts[5], refs[5])
    for f in range(6, 11):
        shift = 2 * (f - 5)  # 30 Hz actions, 15 Hz frames
        np.testing.assert_allclose(_ee_pos(got[f], refs[f])[: H - shift], want5[shift:], atol=1e-5)
        np.testing.assert_allclose(_ee_pos(got[f], refs[f])[H - shift:], want5[-1:].repeat(shift, 0),
                                   atol=1e-5)  # past its end the last target is held
    for f in (1, 2, 3, 4, 5, 11):  # on the path: chunk 0 (frames 1-5) and 10 (frame 11)
        ran = H - 2 * (f - (f - 1) // 5 * 5)
        np.testing.assert_allclose(got[f, :ran], on_path[f, :ran], atol=1e-5)


def test_a_missing_executed_chunk_leaves_nan_and_bad_arguments_are_refused() -> None:
    frames = 8
    refs = _refs(frames)
    stamps, acts = _chunks(frames, refs)
    keep = np.array([1, 2, 3, 6, 7])  # frame 0 and 5 lost: nothing is known to have run
    got = executing_continuations(keep, stamps[keep], acts[keep], refs[keep], CODEC, 5, DT)
    assert np.isnan(got).all()
    with pytest.raises(ValueError, match="exec_every"):
        executing_continuations(np.arange(frames), stamps, acts, refs, CODEC, 0, DT)


def test_the_reader_gives_the_recorders_executing_chunk(tiny_demo) -> None:
    """On a recording made through the topics: frame f's committed chunk is the chunk of
    the last executed frame (every 5th), from f's stamp on, in the same EE targets."""
    path, published, _ = tiny_demo
    ep = read_episode(path, DESC, CODEC, ReaderOptions(require_success=False, min_samples=3))
    assert ep.committed.shape == ep.actions.shape and np.isnan(ep.committed[0]).all()
    assert np.isfinite(ep.committed[1:]).all()
    for f in range(1, len(ep)):
        g = (f - 1) // 5 * 5
        shift = int(round((published[f][0] - published[g][0]) / DT))
        assert shift == 2 * (f - g)
        want = CODEC.decode(published[g][1], published[g][2])
        have = CODEC.decode(ep.committed[f], ep.reference_q[f])
        for arm in DESC.arms:
            np.testing.assert_allclose(have.ee[arm][: H - shift, :3, 3], want.ee[arm][shift:, :3, 3],
                                       atol=1e-5)
            np.testing.assert_allclose(have.gripper[arm][: H - shift], want.gripper[arm][shift:],
                                       atol=1e-5)


def test_easing_goes_on_from_the_prefix_end_and_is_the_label_after_the_ramp() -> None:
    n, h, d = 3, 12, 2
    label = torch.zeros(n, h, d)
    prefix = torch.ones(n, h, d)
    std = torch.full((h, d), 2.0)
    std[4] = 4.0  # the gap is measured in raw units at the prefix's last step (P - 1 = 4)
    plen = torch.tensor([5, 0, 2])
    got = ease_onto_label(label, prefix, plen, 4, std)
    # sample 0: raw gap 1 * 4 = 4 at step 4; steps 5..8 carry 3/4, 2/4, 1/4, 0 of it
    raw = got[0, :, 0] * std[:, 0]
    np.testing.assert_allclose(raw[5:9].numpy(), [3.0, 2.0, 1.0, 0.0], atol=1e-6)
    assert torch.all(got[0, 9:] == 0) and torch.all(got[0, :5] == 0)  # the prefix part as it was
    assert torch.equal(got[1], label[1])  # no prefix, no change
    raw2 = got[2, :, 0] * std[:, 0]  # P = 2: the gap at step 1 (std 2)
    np.testing.assert_allclose(raw2[2:6].numpy(), [1.5, 1.0, 0.5, 0.0], atol=1e-6)
    assert torch.equal(ease_onto_label(label, prefix, plen, 0, std), label)  # 0 steps: off
