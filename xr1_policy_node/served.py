"""The embedded default: the committed checkpoint that `make demo`, `make eval` and the CI's
served-checkpoint test serve, and the task it was trained for (paths relative to the repo).

`checkpoints/xr1-small-full` is trained on config/sim.yaml's full randomisation (cubes anywhere
on the table); `checkpoints/xr1-small` is the earlier two-slot policy (checkpoints/sim_small.yaml),
kept for the tests that need a small trained model and for comparison."""

CHECKPOINT = "checkpoints/xr1-small-full"
SIM_CONFIG = "config/sim.yaml"
NODE_CONFIG = "config/node.yaml"  # served with the node's defaults, as the paper serves
