# xr1_bimanual under the Xiaomi-Robotics-1 release's 60-dim deploy layout: the robot of
# robot.yaml, with its action and state tables replaced, so converted release weights
# (`python -m xr1_policy_node.model convert`) drive this robot through the unchanged node.
# Slots the robot lacks are `unused` (masked; the model's input mask zeroes them too).
extends: robot.yaml

# Actions (30, 60): per arm an EE position delta and axis-angle delta in the current EE frame
# (p + R dp, R exp(aa)), grippers and waist as deltas, the base as a velocity.
action_layout:
  version: 60
  rotation: axis_angle
  entries:
    - {name: left_ee_pos,   slice: [0, 3],   kind: ee_delta_pos,  arm: left,  masked: false}
    - {name: left_ee_rot,   slice: [3, 6],   kind: ee_delta_rot,  arm: left,  masked: false}
    - {name: left_gripper,  slice: [6, 7],   kind: gripper_delta, joint: left_gripper,  masked: false}
    - {name: unused_7,      slice: [7, 8],   kind: unused, masked: true}
    - {name: right_ee_pos,  slice: [8, 11],  kind: ee_delta_pos,  arm: right, masked: false}
    - {name: right_ee_rot,  slice: [11, 14], kind: ee_delta_rot,  arm: right, masked: false}
    - {name: right_gripper, slice: [14, 15], kind: gripper_delta, joint: right_gripper, masked: false}
    - {name: unused_15,     slice: [15, 16], kind: unused, masked: true}
    - {name: waist_yaw,     slice: [16, 17], kind: joint_delta,   joint: waist_yaw, masked: false}
    - {name: base_twist,    slice: [17, 20], kind: base_vel,      masked: false}
    - {name: unused_20_60,  slice: [20, 60], kind: unused, masked: true}

# State (60,): the 7-DoF arms' joints and the grippers; the rest is zero.
state_layout:
  version: 60
  entries:
    - {name: left_arm,      slice: [0, 7],   kind: joint_pos, joints: left_arm}
    - {name: left_gripper,  slice: [7, 8],   kind: joint_pos, joints: [left_gripper]}
    - {name: right_arm,     slice: [8, 15],  kind: joint_pos, joints: right_arm}
    - {name: right_gripper, slice: [15, 16], kind: joint_pos, joints: [right_gripper]}
    - {name: zero_16_60,    slice: [16, 60], kind: zero}
