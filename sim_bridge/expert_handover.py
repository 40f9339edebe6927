"""The handover task's expert: drive, pick, hand over, place, planned from the measured state.

Markov like xr1_policy_node/sim_loop/expert_markov.py, written for the whole robot: the plan
is a list of stages, each a goal for the base, the waist and both arms (EE pose, opening), and
a chunk is a rollout of a first-order law from the measured state towards the current stage's
goal, switching stage once the state (measured, or the rollout's) reaches it. A chunk replanned
from where the previous one's step m put the robot is that chunk from step m on.

  drive      the base to the working pose at the table (twist from the pose error, base
             frame, capped); the arms hold their pose in the base frame
  approach, descend, close, lift   the arm on the cube's side (A) takes it from the top
  to_handover  A brings it to the middle turned square to the base, the other arm (B) comes
             alongside, pointing across (its fingers close on the top and bottom faces, A's
             are on two side faces)
  b_approach, b_close, a_open, a_retreat   both hold, then A lets go and lifts away
  carry      B turns top-down over the bin, the waist turns towards the bin, A goes home
  lower, open, retreat   B places the cube

After the drive the base keeps the same law towards the working pose (it corrects what the
drive left), and the arms' goals are world poses, written in the base frame each step from
the rollout's base pose. Units: m, rad, s; world frame unless said.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from sim_bridge.expert import ExpertChunk, ScriptedExpert
from sim_bridge.expert_plan import GRIPPER_OPEN, EEPose, _rot_angle, _slerp, grasp_rotation
from sim_bridge.task_handover import SIDES, wrap

DOCK = (0.0, 0.0, 0.0)  # world x, y, yaw of the working pose (the pick-and-place start)
# m, where A holds the cube for B (base frame at DOCK; y towards A's side): B's wrist keeps
# 0.3 rad from its joint limits there with the cube tilted +/-0.2 rad in A's grip
HANDOVER = (0.40, 0.05, 1.02)
PRE_HANDOVER = 0.10  # m B waits back from the cube along its approach
B_DEPTH = 0.005  # m B's EE goes past the cube centre along its approach
# m A's EE above the cube centre: the cube hangs below the axis between A's two pads (below
# it, it would swing over and tilt in the grip)
GRASP_OFFSET = 0.006
APPROACH = 0.12  # m above the grasp
LIFT = 0.15  # m above the grasp
CARRY_CLEARANCE = 0.12  # m above the bin rim
RELEASE = 0.03  # m of B's EE above the bin floor
RETREAT = 0.10  # m up after B's release
A_AWAY = (0.10, 0.03)  # m towards A's side, m up: A's move off the cube after the handover
WAIST_PLACE = 0.3  # rad the waist turns towards the bin for the place

SPEED, SLOW, ROT_SPEED, GRIP_RATE = 0.25, 0.07, 1.2, 0.08  # m/s, m/s, rad/s, m/s
WAIST_RATE = 0.4  # rad/s
BASE_GAIN, YAW_GAIN = 1.2, 1.5  # 1/s: twist = gain * pose error
BASE_SPEED, BASE_YAW_RATE = 0.3, 0.6  # m/s, rad/s caps (robot.yaml allows 0.5, 1.0)

POS_TOL, ROT_TOL = 0.006, 0.04  # a move's goal where the fingers act next
VIA_POS_TOL, VIA_ROT_TOL = 0.025, 0.15  # on the measured state, a goal another move follows
WAIST_TOL = 0.02  # rad
BASE_POS_TOL, BASE_YAW_TOL = 0.01, 0.02  # m, rad: the drive is done
GRASPED_WIDTH, OPEN_TOL = 0.046, 0.005  # m: closed on the 4.5 cm cube (its fingers touch) / open


@dataclass(frozen=True)
class ArmGoal:
    pose: EEPose
    gripper: float
    speed: float = SPEED


@dataclass(frozen=True)
class Stage:
    phase: str
    arms: dict[str, ArmGoal]  # both arms' goals (world; base frame in the drive)
    active: tuple[str, ...]  # the arms whose goal must be reached to move on
    waist: float = 0.0
    fingers: str = ""  # the arm whose fingers act (its pose holds)
    via: bool = False  # another move follows: passed within the wider radius when measured
    drive: bool = False  # the base drives; the arms hold in the base frame


@dataclass
class State:
    """What the law acts on: measured, or a rollout's virtual robot."""

    base: np.ndarray  # (3,) world x, y, yaw
    waist: float
    ee: dict[str, EEPose]  # world
    grip: dict[str, float] = field(default_factory=dict)


def base_T(base: np.ndarray) -> np.ndarray:
    c, s = math.cos(base[2]), math.sin(base[2])
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:2, 3] = base[:2]
    return T


def to_T(p: EEPose) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = p.rot, p.pos
    return T


def from_T(T: np.ndarray) -> EEPose:
    return EEPose(T[:3, 3].copy(), T[:3, :3].copy())


def base_twist(base: np.ndarray) -> np.ndarray:
    """(vx, vy, wz) in the base frame towards DOCK: the gains times the error, capped."""
    c, s = math.cos(base[2]), math.sin(base[2])
    dx, dy = DOCK[0] - base[0], DOCK[1] - base[1]
    v = BASE_GAIN * np.array([c * dx + s * dy, -s * dx + c * dy])
    n = float(np.linalg.norm(v))
    if n > BASE_SPEED:
        v *= BASE_SPEED / n
    w = float(np.clip(YAW_GAIN * wrap(DOCK[2] - base[2]), -BASE_YAW_RATE, BASE_YAW_RATE))
    return np.array([v[0], v[1], w])


def _toward(x: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    d = goal - x
    n = float(np.linalg.norm(d))
    return goal.copy() if n <= step else x + d * (step / n)


def _toward1(x: float, goal: float, step: float) -> float:
    return goal if abs(goal - x) <= step else x + math.copysign(step, goal - x)


def _pose_reached(p: EEPose, g: EEPose, pos_tol: float, rot_tol: float) -> bool:
    return (float(np.linalg.norm(g.pos - p.pos)) <= pos_tol
            and _rot_angle(p.rot, g.rot) <= rot_tol)


def _grip_reached(grip: float, goal: float) -> bool:
    if goal < grip - OPEN_TOL:  # closing: done once closed on the cube
        return grip <= max(goal, GRASPED_WIDTH)
    return abs(grip - goal) <= OPEN_TOL


def reached(st: Stage, s: State, home: dict[str, EEPose], measured: bool = True) -> bool:
    """The state alone says whether the stage's goal is reached."""
    if abs(s.waist - st.waist) > WAIST_TOL:
        return False
    if st.drive:
        err = np.hypot(DOCK[0] - s.base[0], DOCK[1] - s.base[1])
        return err <= BASE_POS_TOL and abs(wrap(DOCK[2] - s.base[2])) <= BASE_YAW_TOL
    if st.fingers:
        return _grip_reached(s.grip[st.fingers], st.arms[st.fingers].gripper)
    tol = (VIA_POS_TOL, VIA_ROT_TOL) if st.via and measured else (POS_TOL, ROT_TOL)
    return all(_pose_reached(s.ee[a], st.arms[a].pose, *tol) for a in st.active)


def advance(stages: list[Stage], k: int, s: State, home: dict[str, EEPose],
            measured: bool = True) -> int:
    while k < len(stages) and reached(stages[k], s, home, measured):
        k += 1
    return k


def step(st: Stage | None, s: State, home: dict[str, EEPose], dt: float) -> State:
    """One dt of the law: the base towards DOCK, the rest towards the stage's goals (past the
    last stage everything holds but the base's correction)."""
    tw = base_twist(s.base)
    c, sn = math.cos(s.base[2]), math.sin(s.base[2])
    base = s.base + dt * np.array([c * tw[0] - sn * tw[1], sn * tw[0] + c * tw[1], tw[2]])
    if st is None:
        return State(base, s.waist, dict(s.ee), dict(s.grip))
    waist = _toward1(s.waist, st.waist, WAIST_RATE * dt)
    ee, grip = {}, {}
    for arm, g in st.arms.items():
        grip[arm] = _toward1(s.grip[arm], g.gripper, GRIP_RATE * dt)
        if st.drive:  # held in the base frame, carried by the base
            ee[arm] = from_T(base_T(base) @ to_T(home[arm]))
            continue
        p = s.ee[arm]
        pos = _toward(p.pos, g.pose.pos, g.speed * dt)
        angle = _rot_angle(p.rot, g.pose.rot)
        frac = 1.0 if angle <= ROT_SPEED * dt else ROT_SPEED * dt / angle
        ee[arm] = EEPose(pos, _slerp(p.rot, g.pose.rot, frac))
    return State(base, waist, ee, grip)


def square_to(cube_rot: np.ndarray, nominal: np.ndarray) -> np.ndarray:
    """The EE rotation nearest `nominal` whose approach and closing axes are normals of the
    cube's faces (a cube that swung a little in A's two-finger grip is taken square)."""
    axes = np.concatenate([cube_rot.T, -cube_rot.T])  # the six face normals
    z = axes[int(np.argmax(axes @ nominal[:, 2]))]
    x = axes[int(np.argmax(axes @ nominal[:, 0]))]
    return np.column_stack([x, np.cross(z, x), z])


def plan_handover(arm_a: str, home: dict[str, EEPose], grips: dict[str, float],
                  cube_pos: np.ndarray, cube_rot: np.ndarray, bin_floor: np.ndarray,
                  bin_rim_z: float) -> list[Stage]:
    """The stages of one episode. home: both EEs in the base frame (where the drive holds
    them); the rest in the world frame, with the base at DOCK."""
    arm_b = SIDES[1 - SIDES.index(arm_a)]
    dock = base_T(np.array(DOCK))
    home_w = {a: from_T(dock @ to_T(home[a])) for a in SIDES}
    rot_grasp = grasp_rotation(cube_rot, home_w[arm_a].rot)
    grasp = cube_pos + np.array([0.0, 0.0, GRASP_OFFSET])
    above = grasp + np.array([0.0, 0.0, APPROACH])
    lifted = grasp + np.array([0.0, 0.0, LIFT])
    # A at the handover: top-down, closing along the base's x (the cube square to the base)
    down = np.array([0.0, 0.0, -1.0])
    a_hand = min((np.column_stack([x, np.cross(down, x), down])
                  for x in (dock[:3, 0], -dock[:3, 0])),
                 key=lambda r: _rot_angle(r, rot_grasp))
    side_a = 1.0 if arm_a == "left" else -1.0
    h = dock @ np.array([HANDOVER[0], side_a * HANDOVER[1], HANDOVER[2], 1.0])
    hand = h[:3]
    cube_at = hand - GRASP_OFFSET * down  # the cube centre while A holds it there
    # B: pointing across the base at the cube, closing on its top and bottom faces (A's
    # fingers are on two side faces): from B's top-down home, a quarter turn about the base's x
    z_b = dock[:3, 1] * (1.0 if arm_b == "right" else -1.0)
    up = -down
    b_hand = min((np.column_stack([x, np.cross(z_b, x), z_b]) for x in (up, down)),
                 key=lambda r: _rot_angle(r, home_w[arm_b].rot))
    b_pre = cube_at - PRE_HANDOVER * z_b
    b_take = cube_at + B_DEPTH * z_b
    # B top-down over the bin: the quarter turn back (about its own y, the base's x)
    y_b = b_hand[:, 1]
    b_down = np.column_stack([np.cross(y_b, down), y_b, down])
    over = np.array([bin_floor[0], bin_floor[1], bin_rim_z + CARRY_CLEARANCE])
    release = np.array([bin_floor[0], bin_floor[1], bin_floor[2] + RELEASE])
    waist_place = -WAIST_PLACE if arm_b == "right" else WAIST_PLACE
    op, shut = GRIPPER_OPEN, 0.0

    def goals(a: tuple[np.ndarray, np.ndarray, float], b: tuple[np.ndarray, np.ndarray, float],
              speed_a: float = SPEED, speed_b: float = SPEED) -> dict[str, ArmGoal]:
        return {arm_a: ArmGoal(EEPose(a[0], a[1]), a[2], speed_a),
                arm_b: ArmGoal(EEPose(b[0], b[1]), b[2], speed_b)}

    b_home = (home_w[arm_b].pos, home_w[arm_b].rot, op)
    a_home = (home_w[arm_a].pos, home_w[arm_a].rot, op)
    A, B = (arm_a,), (arm_b,)
    hold_a = (hand, a_hand, shut)
    # A's open fingers slide off the cube towards A's side (straight up is out of reach for a
    # top-down hand that high), a little up
    a_away = hand + dock[:3, 1] * side_a * A_AWAY[0] + np.array([0.0, 0.0, A_AWAY[1]])
    stages = [
        Stage("drive", {a: ArmGoal(home[a], grips.get(a, op)) for a in SIDES}, (), drive=True),
        Stage("approach", goals((above, rot_grasp, op), b_home), A),
        Stage("descend", goals((grasp, rot_grasp, op), b_home, SLOW), A),
        Stage("close", goals((grasp, rot_grasp, shut), b_home), A, fingers=arm_a),
        Stage("lift", goals((lifted, rot_grasp, shut), b_home, SLOW), A),
        Stage("to_handover", goals(hold_a, (b_pre, b_hand, op)), A + B),
        Stage("b_approach", goals(hold_a, (b_take, b_hand, op), speed_b=SLOW), B),
        Stage("b_close", goals(hold_a, (b_take, b_hand, shut)), B, fingers=arm_b),
        Stage("a_open", goals((hand, a_hand, op), (b_take, b_hand, shut)), A, fingers=arm_a),
        Stage("a_retreat", goals((a_away, a_hand, op), (b_take, b_hand, shut),
                                 SLOW), A),
        Stage("carry", goals(a_home, (over, b_down, shut)), A + B, waist=waist_place),
        Stage("lower", goals(a_home, (release, b_down, shut), speed_b=SLOW), B,
              waist=waist_place),
        Stage("open", goals(a_home, (release, b_down, op)), B, waist=waist_place, fingers=arm_b),
        Stage("retreat", goals(a_home, (release + [0, 0, RETREAT], b_down, op), speed_b=SLOW),
              B, waist=waist_place),
    ]
    # as expert_markov's segments: a move another move follows is a via point
    return [dataclasses.replace(st, via=not st.fingers and not st.drive and i + 1 < len(stages)
                                and not stages[i + 1].fingers)
            for i, st in enumerate(stages)]


class HandoverExpert(ScriptedExpert):
    """Chunks of the handover task from the measured state (the bridge's --expert for
    `task: handover`, and the demonstrations' expert)."""

    # phases where a recorder's DART offset would hold the EE off a goal the fingers act at
    quiet_phases = ("drive", "descend", "close", "b_approach", "b_close", "a_open", "lower", "open")

    def __init__(self, sim, codec=None, params=None) -> None:
        super().__init__(sim, codec, params)
        self.stages: list[Stage] = []
        self.k = 0
        self.home: dict[str, EEPose] = {}
        self.b_rotation = np.eye(3)  # B's planned rotation at the handover
        self._waist_col = sim.index.joint_order.index("waist_yaw")

    def measured(self) -> State:
        q = self.sim.joint_positions()
        return State(q[self.sim.index.base_cols].copy(), float(q[self._waist_col]),
                     {a: self._ee_pose(a) for a in SIDES}, {a: self._gripper(a) for a in SIDES})

    def reset(self) -> None:
        sim, spec = self.sim, self.sim.spec
        if spec is None:
            raise RuntimeError("the sim has no episode")
        s = self.measured()
        to_base = np.linalg.inv(base_T(s.base))
        self.home = {a: from_T(to_base @ to_T(s.ee[a])) for a in SIDES}
        cube_pos, cube_rot = sim.task.cube_pose(sim.data, spec.target)
        cube_at_dock = np.linalg.solve(base_T(np.array(DOCK)), np.append(cube_pos, 1.0))
        self.arm = "left" if cube_at_dock[1] >= 0 else "right"
        centre, rot, half = sim.task.bin_interior(sim.data)
        self.stages = plan_handover(self.arm, self.home, s.grip, cube_pos, cube_rot,
                                    centre - rot[:, 2] * half[2], float(centre[2] + half[2]))
        self.k = 0
        b = "right" if self.arm == "left" else "left"
        self.b_rotation = next(st.arms[b].pose.rot for st in self.stages
                               if st.phase == "b_approach")
        self._idle = (self.home[self.arm], 0.0)  # ScriptedExpert's "reset was called" mark
        self._t0 = sim.time

    @property
    def duration(self) -> float:
        return 60.0  # s: goals, not times; a bound for runners that need one

    def phase(self, t: float | None = None) -> str:
        return self.stages[self.k].phase if self.k < len(self.stages) else "done"

    # B's goals from where the cube is measured in A's hand, until B holds it: the cube sits a
    # few mm off the plan in A's fingers and may have swung a little about their axis, and B
    # closes on its top and bottom faces. The position from the start of to_handover, the
    # rotation once A is there (while A turns the cube, its faces are no guide); after B has
    # closed, its goal stays where it took the cube.
    TRACKED = ("to_handover", "b_approach", "b_close")
    HELD = ("a_open", "a_retreat")

    def _track_cube(self) -> None:
        phases = [st.phase for st in self.stages]
        if self.k > phases.index(self.TRACKED[-1]):
            return
        cube, cube_rot = self.sim.task.cube_pose(self.sim.data, self.sim.spec.target)
        b = "right" if self.arm == "left" else "left"
        taken = None
        for i, st in enumerate(self.stages):
            if st.phase not in self.TRACKED + self.HELD:
                continue
            g = st.arms[b]
            if st.phase in self.HELD:
                pose = taken
            else:
                nominal = self.b_rotation
                rot = nominal if st.phase == "to_handover" else square_to(cube_rot, nominal)
                back = PRE_HANDOVER if st.phase == "to_handover" else -B_DEPTH
                pose = EEPose(cube - back * rot[:, 2], rot)  # along B's approach axis
                taken = pose
            arms = dict(st.arms)
            arms[b] = dataclasses.replace(g, pose=pose)
            self.stages[i] = dataclasses.replace(st, arms=arms)

    def rollout(self, s: State, k: int, horizon: int, dt: float) -> tuple[list[State], list[int]]:
        states, ks = [], []
        for _ in range(horizon):
            k = advance(self.stages, k, s, self.home, measured=False)
            s = step(self.stages[k] if k < len(self.stages) else None, s, self.home, dt)
            states.append(s)
            ks.append(k)
        return states, ks

    def chunk(self, horizon: int = 30, step_dt: float = 1.0 / 30.0) -> ExpertChunk:
        from xr1_policy_node.kinematics.codec import ChunkTargets

        if not self.stages:
            raise RuntimeError("HandoverExpert.reset() was not called for this episode")
        q_ref = self.sim.joint_positions()
        s = self.measured()
        self._track_cube()
        self.k = advance(self.stages, self.k, s, self.home)
        states, _ = self.rollout(s, self.k, horizon, step_dt)
        ee = {a: np.empty((horizon, 4, 4)) for a in SIDES}
        twist = np.empty((horizon, 3))
        prev = s
        for i, st in enumerate(states):
            to_base = np.linalg.inv(base_T(st.base))
            for a in SIDES:
                ee[a][i] = to_base @ to_T(st.ee[a])
            twist[i] = base_twist(prev.base)  # the twist that carries step i-1 to step i
            prev = st
        targets = ChunkTargets(
            horizon=horizon, ee=ee,
            gripper={a: np.array([st.grip[a] for st in states]) for a in SIDES},
            joints={"waist_yaw": np.array([st.waist for st in states])}, base_twist=twist)
        actions = self.codec.encode(targets, q_ref)
        return ExpertChunk(actions, q_ref, self.sim.time, step_dt, self.phase())
