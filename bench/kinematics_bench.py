"""Kinematics benchmark: IK per solve and per 30-step chunk (ours vs mink on the same cases),
ruckig cycle cost, and the amortised cost of one 100 Hz control tick.

Cases: random configurations near home, targets 2-5 cm and 3-8 deg away, warm start from the
current configuration; both solvers stop at the same tolerances (robot.yaml ik.tol_*), at most
robot.yaml ik.max_iterations iterations.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from xr1_policy_node.kinematics import (
    ArmIK,
    ChunkSolver,
    RobotDescription,
    RobotModel,
    SafetyGuard,
    Smoother,
)
from xr1_policy_node.kinematics import names as N
from xr1_policy_node.kinematics.rotations import exp_so3, make_T, rotation_angle

N_CASES = 300
N_CHUNKS = 20
H = 30


def _stats(xs: list[float]) -> tuple[float, float]:
    a = np.asarray(xs) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def _cases(desc: RobotDescription, model: RobotModel, rng: np.random.Generator
           ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    out = []
    for k in range(N_CASES):
        arm = N.ARMS[k % 2]
        q = np.array(desc.home)
        for a in desc.arms.values():
            idx = desc.indices(a.joints)
            q[idx] = np.clip(q[idx] + rng.normal(0, 0.25, 7), desc.limits.lower[idx] + 0.05,
                             desc.limits.upper[idx] - 0.05)
        T = model.ee_poses(q)[arm]
        dp = rng.normal(size=3)
        dp *= rng.uniform(0.02, 0.05) / np.linalg.norm(dp)
        w = rng.normal(size=3)
        w *= np.deg2rad(rng.uniform(3, 8)) / np.linalg.norm(w)
        out.append((arm, q, T @ make_T(exp_so3(w), dp)))
    return out


class _Mink:
    """The same IK problem through mink: FrameTask on the EE site, configuration limits, every
    joint but the arm's frozen, iterated until the same tolerances."""

    def __init__(self, desc: RobotDescription, model: RobotModel) -> None:
        import mink

        self.mink = mink
        self.desc, self.model = desc, model
        self.mj = mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
        self.conf = mink.Configuration(self.mj)
        self.limits = [mink.ConfigurationLimit(self.mj)]
        self.tasks, self.freeze = {}, {}
        for arm, spec in desc.arms.items():
            self.tasks[arm] = mink.FrameTask(spec.ee_site, "site", position_cost=1.0,
                                             orientation_cost=1.0, lm_damping=1e-3)
            keep = {self.mj.joint(j).dofadr[0] for j in spec.joints}
            self.freeze[arm] = [mink.DofFreezingTask(self.mj, [d for d in range(self.mj.nv)
                                                               if d not in keep])]
        self.sp = desc.ik

    def solve(self, arm: str, q: np.ndarray, T_base: np.ndarray) -> tuple[np.ndarray, bool, int]:
        mink, conf, sp = self.mink, self.conf, self.sp
        conf.update(self.model.pin_q(q))  # same qpos layout as the MJCF (base frame)
        task = self.tasks[arm]
        task.set_target(mink.SE3.from_matrix(T_base @ self.model.X_inv[arm]))
        site = self.desc.arms[arm].ee_site
        for it in range(sp.max_iterations + 1):
            T = conf.get_transform_frame_to_world(site, "site").as_matrix()
            ep = np.linalg.norm(T[:3, 3] - T_base[:3, 3])
            er = rotation_angle(T[:3, :3].T @ T_base[:3, :3])
            if (ep < sp.tol_pos and er < sp.tol_rot) or it == sp.max_iterations:
                break
            v = mink.solve_ik(conf, [task], 1.0, "daqp", damping=1e-6, limits=self.limits,
                              constraints=self.freeze[arm])
            conf.integrate_inplace(v, 1.0)
        return conf.q.copy(), bool(ep < sp.converged_pos and er < sp.converged_rot), it


def run() -> dict:
    desc = RobotDescription.load(N.ROBOT_YAML)
    model = RobotModel(desc)
    rng = np.random.default_rng(0)
    cases = _cases(desc, model, rng)
    iks = {a: ArmIK(desc, a, model) for a in desc.arms}
    mk = _Mink(desc, model)

    # -- per IK solve ----------------------------------------------------------------------------
    ours, theirs, it_o, it_m, ok_o, ok_m = [], [], [], [], 0, 0
    for arm, q, T in cases:
        ik = iks[arm]
        t0 = time.perf_counter()
        r = ik.solve(T, q, q[ik.cols])
        ours.append(time.perf_counter() - t0)
        it_o.append(r.iterations)
        ok_o += r.converged
        t0 = time.perf_counter()
        _, ok, it = mk.solve(arm, q, T)
        theirs.append(time.perf_counter() - t0)
        it_m.append(it)
        ok_m += ok
    o_med, o_p99 = _stats(ours)
    m_med, m_p99 = _stats(theirs)

    # -- per 30-step chunk (both arms, targets drifting 2-5 cm over the chunk) -------------------
    solver = ChunkSolver(desc, model)
    chunk_o, chunk_m = [], []
    for _ in range(N_CHUNKS):
        q = cases[int(rng.integers(len(cases)))][1]
        a = np.zeros((H, desc.action_layout.dim))
        s = np.linspace(0.0, 1.0, H)[:, None]
        for arm in desc.arms:
            d = rng.normal(size=3)
            a[:, desc.action_layout.entry(f"{arm}_ee_pos").slice] = \
                s * d / np.linalg.norm(d) * rng.uniform(0.02, 0.05)
            a[:, desc.action_layout.entry(f"{arm}_ee_rot").slice] = s * rng.normal(0, 0.08, 3)
        t0 = time.perf_counter()
        solver.solve(a, q, q)
        chunk_o.append(time.perf_counter() - t0)
        targets = solver.codec.decode(a, q)
        t0 = time.perf_counter()
        qm = q.copy()
        for i in range(H):
            for arm in desc.arms:
                qq, _, _ = mk.solve(arm, qm, targets.ee[arm][i])
                cols = desc.indices(desc.arms[arm].joints)
                qm[cols] = qq[model.q_index[cols]]
        chunk_m.append(time.perf_counter() - t0)
    co_med, co_p99 = _stats(chunk_o)
    cm_med, cm_p99 = _stats(chunk_m)

    # -- ruckig cycle cost, all position-controlled joints --------------------------------------
    dt = 1.0 / desc.control.rate_hz
    sm = Smoother(desc, dt)
    guard = SafetyGuard(desc, dt)
    home = np.array(desc.home[desc.indices(desc.position_joints)])
    sm.reset(home)
    guard.reset(home)
    new_t, keep_t, guard_t = [], [], []
    for k in range(600):
        if k % 3 == 0:
            tgt = home + 0.05 * np.sin(0.01 * k + np.arange(sm.n))
            t0 = time.perf_counter()
            sm.set_waypoint(tgt, 0.1 * np.cos(0.01 * k + np.arange(sm.n)), None,
                            1.0 / 30.0)
            p, v, _ = sm.update()
            new_t.append(time.perf_counter() - t0)
        else:
            t0 = time.perf_counter()
            p, v, _ = sm.update()
            keep_t.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        guard.check(p, v, np.zeros(3))
        guard_t.append(time.perf_counter() - t0)
    rn_med, rn_p99 = _stats(new_t)
    rk_med, rk_p99 = _stats(keep_t)
    g_med, g_p99 = _stats(guard_t)
    # one chunk (30 steps at 30 Hz) covers 100 ticks at 100 Hz; 30 of them get a new waypoint
    ticks = H * desc.control.rate_hz * desc.control.chunk_dt
    tick_us = co_med / ticks + (30 * rn_med + (ticks - 30) * rk_med) / ticks + g_med

    res = {
        "ik_solve_us_median": o_med, "ik_solve_us_p99": o_p99,
        "ik_iterations_median": float(np.median(it_o)), "ik_converged_frac": ok_o / N_CASES,
        "mink_solve_us_median": m_med, "mink_solve_us_p99": m_p99,
        "mink_iterations_median": float(np.median(it_m)), "mink_converged_frac": ok_m / N_CASES,
        "ik_vs_mink_ratio_median": o_med / m_med,
        "chunk30_us_median": co_med, "chunk30_us_p99": co_p99,
        "mink_chunk30_us_median": cm_med, "mink_chunk30_us_p99": cm_p99,
        "chunk_vs_mink_ratio_median": co_med / cm_med,
        "ruckig_update_new_target_us_median": rn_med, "ruckig_update_new_target_us_p99": rn_p99,
        "ruckig_update_us_median": rk_med, "ruckig_update_us_p99": rk_p99,
        "ruckig_dofs": sm.n,
        "safety_guard_us_median": g_med, "safety_guard_us_p99": g_p99,
        "control_tick_us_amortised": tick_us,
    }
    print(f"IK per solve (2-5 cm, 3-8 deg, warm): ours median {o_med:.0f} us p99 {o_p99:.0f} us "
          f"({np.median(it_o):.0f} it, {ok_o}/{N_CASES} converged) | mink median {m_med:.0f} us "
          f"p99 {m_p99:.0f} us ({np.median(it_m):.0f} it, {ok_m}/{N_CASES}) | ratio "
          f"{o_med / m_med:.2f} (goal <= 0.6)")
    print(f"30-step chunk, both arms: ours median {co_med / 1e3:.2f} ms p99 {co_p99 / 1e3:.2f} ms "
          f"| mink median {cm_med / 1e3:.2f} ms p99 {cm_p99 / 1e3:.2f} ms | ratio "
          f"{co_med / cm_med:.2f}")
    print(f"ruckig ({sm.n} DoF): new target {rn_med:.1f} us (p99 {rn_p99:.1f}), no new target "
          f"{rk_med:.1f} us (p99 {rk_p99:.1f}); safety guard {g_med:.1f} us")
    print(f"control tick amortised (decode + IK share + ruckig + clamps): {tick_us:.0f} us "
          f"(goal < 500 us)")
    return res


if __name__ == "__main__":
    run()
