"""ruckig smoothing: limits hold on random target streams, a 30 Hz chunk stream is tracked,
new targets mid-motion stay continuous, hold() stops smoothly; the base twist likewise."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from xr1_policy_node.kinematics import BaseSmoother, RobotDescription, Smoother

DT = 0.01
# Numerical slack on limit checks: ruckig's own tolerance plus finite differencing.
TOL = 1e-6
# Stated tracking error (rad or m) of a smooth 30 Hz chunk stream at 100 Hz, see the test.
TRACKING_BOUND = 0.02  # measured 0.012 (rad, joint with the largest amplitude 0.3 rad)


def _home(desc: RobotDescription) -> np.ndarray:
    return np.array(desc.home[desc.indices(desc.position_joints)])


def _check_limits(s: Smoother, jerk: np.ndarray, log: list) -> None:
    p, v, a = (np.array(x) for x in zip(*log, strict=True))
    assert np.all(np.abs(v) <= s.vmax * (1 + TOL) + TOL)
    assert np.all(np.abs(a) <= s.amax * (1 + TOL) + TOL)
    # jerk from the sampled accelerations; velocity also consistent with the positions
    j = np.diff(a, axis=0) / DT
    assert np.all(np.abs(j) <= jerk * (1 + 1e-3) + 1e-3)
    dp = np.diff(p, axis=0)
    assert np.all(np.abs(dp) <= s.vmax * DT * (1 + 1e-3) + TOL)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_limits_hold_on_random_target_streams(desc, seed: int) -> None:
    rng = np.random.default_rng(seed)
    s = Smoother(desc, DT)
    jerk = np.array(desc.limits.select(s.joints).jerk)
    lo = np.where(np.isfinite(s.lower), s.lower, -1.0)
    hi = np.where(np.isfinite(s.upper), s.upper, 1.0)
    log = [s.state]
    for _ in range(30):
        # random targets anywhere in range, random (even over-limit) velocities/accelerations,
        # random durations, replaced at random times mid-motion
        s.set_waypoint(rng.uniform(lo, hi), rng.normal(0, 2.0, s.n) * s.vmax,
                       rng.normal(0, 2.0, s.n) * s.amax, float(rng.uniform(0, 0.2)))
        for _ in range(int(rng.integers(1, 15))):
            log.append(s.update())
        if rng.random() < 0.1:
            s.hold()
    _check_limits(s, jerk, log)
    assert s.errors == 0


def test_tracks_a_smooth_30hz_chunk_stream(desc) -> None:
    # a smooth reference motion of every joint (0.5 Hz, a quarter of each joint's velocity
    # limit in amplitude-frequency), sampled as 30 Hz chunk waypoints with position, velocity
    # and acceleration; the 100 Hz output stays within TRACKING_BOUND of the reference.
    s = Smoother(desc, DT)
    home = _home(desc)
    f = 0.5
    amp = np.minimum(0.25 * s.vmax / (2 * np.pi * f), 0.3)
    amp = np.minimum(amp, 0.45 * (s.upper - s.lower))
    center = np.clip(home, s.lower + amp, s.upper - amp)
    # (the reference spans center +- amp)
    w = 2 * np.pi * f

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # starts at rest (-cos), like a robot at rest picking up a chunk stream
        return (center - amp * np.cos(w * t), amp * w * np.sin(w * t),
                amp * w * w * np.cos(w * t))

    s.reset(ref(0.0)[0])
    chunk_dt = 1.0 / 30.0
    errs, next_i, t = [], 1, 0.0
    jerk = np.array(desc.limits.select(s.joints).jerk)
    log = [s.state]
    for k in range(1, 400):
        t_now = (k - 1) * DT
        # the next waypoint: the first chunk step at or after this tick's output time
        while next_i * chunk_dt < t_now + DT - 1e-12:
            next_i += 1
        t_i = next_i * chunk_dt
        if k == 1 or t_i != t:
            s.set_waypoint(*ref(t_i), min_duration=t_i - t_now)
            t = t_i
        p, v, a = s.update()
        log.append((p, v, a))
        if k * DT >= 0.5:  # after the start-up transient
            errs.append(np.abs(p - ref(k * DT)[0]))
    err = np.max(errs)
    assert err < TRACKING_BOUND, err
    assert s.underruns == 0 and s.errors == 0
    _check_limits(s, jerk, log)


def test_new_target_mid_motion_is_continuous_and_hold_stops(desc) -> None:
    s = Smoother(desc, DT)
    home = _home(desc)
    s.set_waypoint(home + 0.3 * np.sign(np.random.default_rng(0).normal(size=s.n)) * 0.1,
                   min_duration=0.5)
    log = [s.state]
    for _ in range(20):
        log.append(s.update())
    moving = log[-1][1].copy()
    assert np.abs(moving).max() > 0.05
    s.set_waypoint(home - 0.05, min_duration=0.3)  # reverse direction mid-motion
    for _ in range(10):
        log.append(s.update())
    s.hold()
    for _ in range(200):
        log.append(s.update())
    _check_limits(s, np.array(desc.limits.select(s.joints).jerk), log)
    p, v, a = log[-1]
    assert np.abs(v).max() < 1e-9 and np.abs(a).max() < 1e-9
    assert s.update()[0].tolist() == p.tolist()  # stays put after stopping


def test_reaching_a_moving_waypoint_without_a_next_one_brakes(desc) -> None:
    s = Smoother(desc, DT)
    home = _home(desc)
    s.set_waypoint(home + 0.02, 0.2 * s.vmax, None, 0.1)
    log = [s.state]
    for _ in range(150):
        log.append(s.update())
    assert s.underruns == 1
    assert np.abs(log[-1][1]).max() < 1e-9
    _check_limits(s, np.array(desc.limits.select(s.joints).jerk), log)


def test_base_twist_through_velocity_interface(desc) -> None:
    b = BaseSmoother(desc, DT)
    lim = desc.limits.select(desc.base_joints)
    log = []
    b.set_twist(np.array([2.0, -0.3, 0.8]))  # vx over the cap
    for _ in range(200):
        log.append(b.update())
    b.hold()
    for _ in range(200):
        log.append(b.update())
    tw = np.array([x[0] for x in log])
    acc = np.array([x[1] for x in log])
    assert np.all(np.abs(tw) <= np.asarray(desc.safety.base_vel) + TOL)
    assert np.all(np.abs(acc) <= np.asarray(lim.acc) + TOL)
    assert np.all(np.abs(np.diff(tw, axis=0)) <= np.asarray(lim.acc) * DT + TOL)
    assert tw[199, 0] > 0.45 and np.abs(tw[-1]).max() < 1e-9
