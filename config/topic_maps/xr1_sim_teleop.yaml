# The sim bridge's recordings as a teleoperator's would be (`record --no-chunk-topic --noise 0`),
# labels derived from the recorded motion (data/topic_map.py) with two rules the motion alone
# cannot give (data/labels.LabelRules; checkpoints/README.md, "Derived labels beside chunk labels"):
cameras:
  ego: /camera/ego/image_raw
  left_wrist: /camera/left_wrist/image_raw
  right_wrist: /camera/right_wrist/image_raw
joint_states: /joint_states
joint_names: {}          # the bridge names its joints as config/robots/xr1_bimanual/robot.yaml
base_twist: /odom        # nav_msgs/Odometry, as the bridge and the demo recorder publish it
task:
  topic: /instruction
failed: []
action_rate_hz: 30
sample_rate_hz: 0        # one sample per ego frame (15 Hz)
max_gap_s: 0.5
camera_tolerance_s: 0.05
labels:
  grasp_below: 0.06      # the grippers open to 0.08 m and stall on a cube at about 0.044 m:
  grasp_command: 0.02    # an opening under 0.06 is labelled the 0.02 m close the expert gives
  twist_deadband: [0.02, 0.02, 0.1]  # the arms' reaction jitters the standing base (p99 wz 0.034 rad/s)
