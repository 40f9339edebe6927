# The sim bridge's recordings (python -m xr1_policy_node.recording record, or the demo
# recorder) as training data with labels derived from the recorded motion: data/topic_map.py.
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
