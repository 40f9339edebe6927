# Health and timing of the xr1 policy node, published at a few Hz on /xr1/status.

std_msgs/Header header

# Mode of the executor.
uint8 MODE_IDLE = 0        # no instruction (or paused by an empty one): holding
uint8 MODE_WAITING = 1     # instruction given, waiting for fresh observations or a first chunk
uint8 MODE_RUNNING = 2     # executing chunks
uint8 MODE_DEGRADED = 3    # running with a slowed chunk clock (inference slower than the prefix budget)
uint8 MODE_HOLDING = 4     # holding because of a fault (stale input, NaN, late chunk, ...)
uint8 MODE_ESTOP = 5       # latched emergency stop
uint8 mode
string mode_name

string instruction
uint32 episode_id
bool dry_run
bool estop

# Chunk bookkeeping.
uint64 chunk_id             # id of the chunk being executed
uint32 chunk_step           # index of the action being executed inside it
uint64 chunks_received
uint64 chunks_dropped
uint64 actions_dropped      # actions whose time had passed when their chunk arrived
uint64 commands_published
uint64 clamps_total

# Latency percentiles, seconds (NaN before the first sample).
float64 preprocess_latency_p50
float64 preprocess_latency_p99
float64 inference_latency_p50
float64 inference_latency_p99
float64 end_to_end_latency_p50   # observation stamp to first command using it
float64 end_to_end_latency_p99

# Where the end-to-end latency goes, per stage of a chunk (seconds, NaN before the first):
# transport (camera stamp -> frame in the node), frame_wait (-> observation formed and sent),
# worker (preprocess + inference + IK), pipe (IPC and the poll at the next tick),
# to_command (result taken -> first command using it). Parallel arrays.
string[] latency_stages
float64[] latency_stages_p50
float64[] latency_stages_p99

# Active faults, machine-readable codes such as "stale:/camera/ego/image_raw", "model_nan".
string[] faults
