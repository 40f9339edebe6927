"""`python -m xr1_policy_node.eval`: the name users type for the sim-in-the-loop evaluation,
which lives with the other tools that drive the sim (xr1_policy_node/sim_loop/eval/)."""
