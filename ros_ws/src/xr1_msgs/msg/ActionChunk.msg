# A chunk of H future actions predicted by the xr1 policy from one observation.
# Every action is relative to reference_state (the robot state of that observation),
# never to the state at execution time: a_{t+i} = T_t^-1 T_{t+i} per arm.

# stamp: time of the observation the chunk was computed from (sim time under use_sim_time).
std_msgs/Header header

# Monotonic per producer; a consumer uses it to detect drops and reordering.
uint64 chunk_id

# Episode the chunk belongs to; chunks of an older episode are dropped.
uint32 episode_id

# H, D: actions is row-major (horizon, action_dim).
uint32 horizon
uint32 action_dim

# Seconds between consecutive actions of the chunk (1/30 s at the default chunk rate).
float64 step_dt

# Denormalised actions, row-major (horizon, action_dim), in the robot's action layout.
float32[] actions

# Name of the action layout table these actions follow (robot.yaml: action_layout.version).
string layout_version

# Number of leading actions that were given to the model as the clean, committed prefix.
uint32 prefix_length

# Robot state the actions are relative to (positions in the robot's joint order).
sensor_msgs/JointState reference_state

# Who produced it (checkpoint name, "scripted_expert", ...), and inference latency in seconds.
string source
float64 inference_latency
