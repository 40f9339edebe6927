# xr1_bimanual: everything the kinematics, runtime and sim need beside the MJCF.
# One source of truth: robot.xml (geometry) + this file (order, groups, limits, layouts).
# Another robot needs only a new pair of files. Units: m, rad, s.
name: xr1_bimanual
mjcf: robot.xml            # relative to this file; robot only, included by scene.xml / task scenes

# The /joint_states order (docs/ARCHITECTURE.md). Mimic finger joints are not in it.
joint_order: [base_x, base_y, base_yaw, torso_lift, waist_yaw, head_pan, head_tilt,
              left_arm_joint1, left_arm_joint2, left_arm_joint3, left_arm_joint4,
              left_arm_joint5, left_arm_joint6, left_arm_joint7, left_gripper,
              right_arm_joint1, right_arm_joint2, right_arm_joint3, right_arm_joint4,
              right_arm_joint5, right_arm_joint6, right_arm_joint7, right_gripper]
mimic_joints: {left_gripper_mimic: {joint: left_gripper, multiplier: 0.5},
               right_gripper_mimic: {joint: right_gripper, multiplier: 0.5}}

groups:
  base: [base_x, base_y, base_yaw]
  torso: [torso_lift]
  waist: [waist_yaw]
  head: [head_pan, head_tilt]
  left_arm: [left_arm_joint1, left_arm_joint2, left_arm_joint3, left_arm_joint4,
             left_arm_joint5, left_arm_joint6, left_arm_joint7]
  left_gripper: [left_gripper]
  right_arm: [right_arm_joint1, right_arm_joint2, right_arm_joint3, right_arm_joint4,
              right_arm_joint5, right_arm_joint6, right_arm_joint7]
  right_gripper: [right_gripper]

# The base is velocity-controlled: base_x / base_y are slides along WORLD x / y, base_yaw a hinge
# about world z. A twist (vx, vy, wz) in the base frame (REP-103) is applied by the sim as
#   xdot = cos(yaw) vx - sin(yaw) vy,  ydot = sin(yaw) vx + cos(yaw) vy,  yawdot = wz.
base:
  joints: [base_x, base_y, base_yaw]
  twist_frame: base_link
  site: base_link

# Per joint: pos [lower, upper] (null = unbounded), vel, acc, jerk (absolute values).
# Position limits sit a little inside the MJCF ranges so IK never drives into the hard stops.
limits:
  base_x:           {pos: null,           vel: 0.5, acc: 1.0,  jerk: 5.0}
  base_y:           {pos: null,           vel: 0.5, acc: 1.0,  jerk: 5.0}
  base_yaw:         {pos: null,           vel: 1.0, acc: 2.0,  jerk: 10.0}
  torso_lift:       {pos: [0.0, 0.3],     vel: 0.15, acc: 0.6, jerk: 6.0}
  waist_yaw:        {pos: [-1.45, 1.45],  vel: 1.0, acc: 3.0,  jerk: 20.0}
  head_pan:         {pos: [-1.25, 1.25],  vel: 2.0, acc: 8.0,  jerk: 60.0}
  head_tilt:        {pos: [-0.55, 0.75],  vel: 2.0, acc: 8.0,  jerk: 60.0}
  left_arm_joint1:  {pos: [-1.95, 2.55],  vel: 2.0, acc: 8.0,  jerk: 80.0}
  left_arm_joint2:  {pos: [-1.75, 1.75],  vel: 2.0, acc: 8.0,  jerk: 80.0}
  left_arm_joint3:  {pos: [-2.75, 2.75],  vel: 2.2, acc: 10.0, jerk: 100.0}
  left_arm_joint4:  {pos: [-2.75, 0.05],  vel: 2.2, acc: 10.0, jerk: 100.0}
  left_arm_joint5:  {pos: [-2.75, 2.75],  vel: 2.6, acc: 12.0, jerk: 120.0}
  left_arm_joint6:  {pos: [-2.55, 2.55],  vel: 2.6, acc: 12.0, jerk: 120.0}
  left_arm_joint7:  {pos: [-2.85, 2.85],  vel: 2.6, acc: 12.0, jerk: 120.0}
  left_gripper:     {pos: [0.0, 0.09],    vel: 0.2, acc: 2.0,  jerk: 40.0}
  right_arm_joint1: {pos: [-1.95, 2.55],  vel: 2.0, acc: 8.0,  jerk: 80.0}
  right_arm_joint2: {pos: [-1.75, 1.75],  vel: 2.0, acc: 8.0,  jerk: 80.0}
  right_arm_joint3: {pos: [-2.75, 2.75],  vel: 2.2, acc: 10.0, jerk: 100.0}
  right_arm_joint4: {pos: [-2.75, 0.05],  vel: 2.2, acc: 10.0, jerk: 100.0}
  right_arm_joint5: {pos: [-2.75, 2.75],  vel: 2.6, acc: 12.0, jerk: 120.0}
  right_arm_joint6: {pos: [-2.55, 2.55],  vel: 2.6, acc: 12.0, jerk: 120.0}
  right_arm_joint7: {pos: [-2.85, 2.85],  vel: 2.6, acc: 12.0, jerk: 120.0}
  right_gripper:    {pos: [0.0, 0.09],    vel: 0.2, acc: 2.0,  jerk: 40.0}

# Arms: the EE site in the MJCF and the fixed transform X from that site (the robot's native EE
# frame) to the unified UMI EE frame (origin between the closed fingertips, +z approach,
# +x closing axis, +y = z x x). Our sites are already unified, so X = identity; a robot whose
# site is its flange sets X here (a native relative action a becomes X^-1 a X).
arms:
  left:
    joints: left_arm
    gripper: left_gripper
    ee_site: left_ee
    ee_transform: {xyz: [0.0, 0.0, 0.0], quat_wxyz: [1.0, 0.0, 0.0, 0.0]}
    wrist_camera: left_wrist_camera
  right:
    joints: right_arm
    gripper: right_gripper
    ee_site: right_ee
    ee_transform: {xyz: [0.0, 0.0, 0.0], quat_wxyz: [1.0, 0.0, 0.0, 0.0]}
    wrist_camera: right_wrist_camera

cameras:
  ego: {name: ego_camera, frame_id: ego_camera_optical_frame}
  left_wrist: {name: left_wrist_camera, frame_id: left_wrist_camera_optical_frame}
  right_wrist: {name: right_wrist_camera, frame_id: right_wrist_camera_optical_frame}

# Start posture: both grippers 0.45 m ahead, 0.95 m high, 0.22 m out, pointing down, elbows out.
home:
  torso_lift: 0.15
  left_arm_joint1: 0.247
  left_arm_joint2: 1.012
  left_arm_joint3: 1.591
  left_arm_joint4: -2.115
  left_arm_joint5: -1.339
  left_arm_joint6: 1.444
  left_arm_joint7: -1.119
  left_gripper: 0.08
  right_arm_joint1: 0.247
  right_arm_joint2: -1.012
  right_arm_joint3: -1.591
  right_arm_joint4: -2.115
  right_arm_joint5: 1.339
  right_arm_joint6: 1.444
  right_arm_joint7: 1.119
  right_gripper: 0.08

control:
  rate_hz: 100.0            # control tick (Smoother, SafetyGuard)
  chunk_dt: 0.0333333333    # time between chunk steps (30 Hz actions)

ik:
  max_iterations: 20
  tol_pos: 1.0e-5           # m
  tol_rot: 1.0e-4           # rad
  damping: 1.0e-6           # LM damping floor (lambda^2 added to J J^T, scaled by the error)
  posture_weight: 1.0e-3    # pulls the redundant DoF toward the warm start / home (0 = off)
  converged_pos: 1.0e-4     # a result within these is "converged"; else "best effort"
  converged_rot: 1.0e-3

safety:
  max_ee_step_pos: 0.05     # m between consecutive chunk steps (and from the reference pose)
  max_ee_step_rot: 0.35     # rad, same
  workspace:                # EE positions in the base frame (base_link), clamped into this box
    min: [0.0, -0.75, 0.70]
    max: [0.95, 0.75, 1.60]
  base_vel: [0.5, 0.5, 1.0] # |vx|, |vy| m/s, |wz| rad/s

# Action layout v1: the table of docs/ARCHITECTURE.md. D = 19 with axis-angle rotations; with
# `rotation: rot6d` every ee_delta_rot entry is 6 wide (first two columns of R, column-major).
action_layout:
  version: 1
  rotation: axis_angle
  entries:
    - {name: left_ee_pos,  slice: [0, 3],   kind: ee_delta_pos, arm: left,  masked: false}
    - {name: left_ee_rot,  slice: [3, 6],   kind: ee_delta_rot, arm: left,  masked: false}
    - {name: left_gripper, slice: [6, 7],   kind: gripper_abs,  joint: left_gripper,  masked: false}
    - {name: right_ee_pos, slice: [7, 10],  kind: ee_delta_pos, arm: right, masked: false}
    - {name: right_ee_rot, slice: [10, 13], kind: ee_delta_rot, arm: right, masked: false}
    - {name: right_gripper, slice: [13, 14], kind: gripper_abs, joint: right_gripper, masked: false}
    - {name: base_twist,   slice: [14, 17], kind: base_vel,     masked: false}
    - {name: waist_yaw,    slice: [17, 18], kind: joint_delta,  joint: waist_yaw,  masked: false}
    - {name: torso_lift,   slice: [18, 19], kind: joint_delta,  joint: torso_lift, masked: false}

# State layout v1 (the policy's state input, S = 38): EE poses in the base frame from FK,
# grippers, arm joints, and the torso/waist/head joints. Base odometry is not part of it.
state_layout:
  version: 1
  entries:
    - {name: left_ee_pos,    slice: [0, 3],   kind: ee_pos,    arm: left}
    - {name: left_ee_rot6d,  slice: [3, 9],   kind: ee_rot6d,  arm: left}
    - {name: left_gripper,   slice: [9, 10],  kind: joint_pos, joints: [left_gripper]}
    - {name: left_arm,       slice: [10, 17], kind: joint_pos, joints: left_arm}
    - {name: right_ee_pos,   slice: [17, 20], kind: ee_pos,    arm: right}
    - {name: right_ee_rot6d, slice: [20, 26], kind: ee_rot6d,  arm: right}
    - {name: right_gripper,  slice: [26, 27], kind: joint_pos, joints: [right_gripper]}
    - {name: right_arm,      slice: [27, 34], kind: joint_pos, joints: right_arm}
    - {name: body,           slice: [34, 38], kind: joint_pos, joints: [torso_lift, waist_yaw, head_pan, head_tilt]}
