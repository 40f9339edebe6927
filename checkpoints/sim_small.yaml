# Task variant for the small trained checkpoint (checkpoints/xr1-small): config/sim.yaml with a
# reduced randomisation of object poses, so a policy trained from scratch in 45 CPU-minutes can
# learn it. The two cubes sit in two slots (y about +0.15 and -0.15, +/-2 cm, forced by the
# 0.3 m minimum separation), in random colour order, so the instruction decides which arm and
# which slot; x +/-2 cm, yaw +/-0.3 rad, bin jitter +/-1 cm; instructions in the six training
# phrasings of sim_bridge/task.py. Everything else is config/sim.yaml.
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
    task: "pick_place"
    publish_instruction: true
    phrasings: "train"            # the six training phrasings; eval adds the held-out ones
    episode_timeout_s: 60.0
    cube_x_min: 0.4
    cube_x_max: 0.44
    cube_y_min: -0.17
    cube_y_max: 0.17
    cube_yaw_range: 0.3
    cube_min_separation: 0.3
    bin_x: 0.6
    bin_y: 0.0
    bin_jitter: 0.01
    bin_keep_out: 0.13
    rest_speed: 0.05
    lift_height: 0.05
    reach_distance: 0.04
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
    action_chunk_topic: "xr1/action_chunk"
    expert_enabled: false
    expert_replan_steps: 10
    expert_chunk_dt: 0.03333333333333333
