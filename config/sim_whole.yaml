# The handover task (issue 36, "the whole robot"): the base starts 0.5-0.9 m back from the
# table at a random heading, the cubes lie on one side, the bin on the other beyond that arm's
# reach; drive, pick, hand the cube to the other gripper, place it. ROS 2 params format; every
# key is a field of sim_bridge.config.SimConfig, where its meaning and unit are documented.
sim_bridge:
  ros__parameters:
    scene_file: "sim_bridge/assets/pick_place.xml"
    robot_yaml: "config/robots/xr1_bimanual/robot.yaml"
    physics_timestep: 0.002
    speed: 1.0
    control_rate_hz: 100.0
    joint_state_rate_hz: 100.0
    seed: 0
    cameras_enabled: true
    camera_rate_hz: 15.0
    camera_width: 224
    camera_height: 224
    watchdog_timeout_ms: 500.0
    position_tolerance: 1.0e-06
    task: "handover"
    publish_instruction: true
    episode_timeout_s: 60.0
    cube_x_min: 0.38
    cube_x_max: 0.5
    cube_y_min: 0.1
    cube_y_max: 0.28
    cube_yaw_range: 0.6
    cube_min_separation: 0.1
    bin_x: 0.6
    bin_y: 0.51
    bin_jitter: 0.01
    bin_keep_out: 0.13
    rest_speed: 0.05
    lift_height: 0.05
    reach_distance: 0.04
    base_start_x_min: -0.9
    base_start_x_max: -0.5
    base_start_y_range: 0.1
    base_start_yaw_range: 0.4
    arrive_distance: 0.12
    arrive_yaw: 0.1
    base_keep_out: 0.04
    base_keep_out_lookahead: 0.05
    joint_states_topic: "joint_states"
    trajectory_topic: "joint_trajectory_controller/joint_trajectory"
    cmd_vel_topic: "cmd_vel"
    ego_camera_topic: "camera/ego/image_raw"
    left_wrist_camera_topic: "camera/left_wrist/image_raw"
    right_wrist_camera_topic: "camera/right_wrist/image_raw"
    instruction_topic: "instruction"
    reset_topic: "sim/reset"
    task_topic: "sim/task"
    success_topic: "sim/success"
    milestones_topic: "sim/milestones"
    stats_topic: "sim/stats"
    base_safety_topic: "sim/base_safety"
    action_chunk_topic: "xr1/action_chunk"
    expert_enabled: false
    expert_replan_steps: 10
    expert_chunk_dt: 0.03333333333333333
