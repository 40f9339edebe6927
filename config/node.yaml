# xr1 policy node parameters (ROS 2 params format). Every key is a field of
# xr1_policy_node.runtime.config.NodeConfig, where its meaning and unit are documented.
xr1_policy_node:
  ros__parameters:
    role: "combined"             # combined | inference | executor
    checkpoint: ""               # or --checkpoint DIR
    scripted_policy: ""
    robot_description: "config/robots/xr1_bimanual/robot.yaml"
    use_sim_time: true           # follow /clock from the sim bridge
    time_base: "stamp"
    control_rate_hz: 100.0
    chunk_rate_hz: 30.0
    trigger_remaining: 10        # XR-0: next inference when fewer than k actions remain
    max_prefix_steps: 6          # trained prefix budget (XR-0: 1..6)
    degrade_policy: "slow"       # slow | hold
    min_chunk_clock_scale: 0.3
    image_width: 224
    image_height: 224
    camera_staleness_s: 0.5
    joint_state_staleness_s: 0.3
    camera_state_tolerance_s: 0.25
    max_instruction_bytes: 1024
    dry_run: false
    worker: "process"            # process | thread
    cameras_in_worker: "auto"    # true: the process worker subscribes to the cameras itself; auto: on with >= 4 CPUs
    inference_extra_delay_s: 0.0
    control_priority: 50         # SCHED_FIFO of the wall-clock control thread; 0: normal
    executor_priority: -1        # SCHED_FIFO of the thread running the callbacks (10: below it); -1: auto, 10 with >= 4 CPUs
    worker_nice: 0               # 1..19: the inference worker yields the CPU (see NodeConfig)
    torch_threads: 1             # 0: one per core (torch default); see NodeConfig
    device: "auto"               # auto (CUDA when torch sees a GPU) | cpu | cuda | cuda:N
    dtype: ""                    # "": the checkpoint's | float32 | bfloat16 | float16
    status_rate_hz: 5.0
    worker_start_timeout_s: 120.0
    inference_timeout_s: 10.0
    publish_plans: true          # xr1/plan/*, xr1/executed/* for RViz / Foxglove (off the control thread)
    plan_frame_id: "base_link"   # the base frame as TF names it (bridge frame_prefix + base_link)
    command_lead_s: 0.02
    command_brake_s: 0.1         # a rest point after each command: one up to 0.1 s late is followed, not rejected
    latency_window: 200
