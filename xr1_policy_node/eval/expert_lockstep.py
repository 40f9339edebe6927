"""`python -m xr1_policy_node.eval.expert_lockstep`: xr1_policy_node/sim_loop/eval/expert_lockstep.py."""

import sys

from xr1_policy_node.sim_loop.eval.expert_lockstep import main

if __name__ == "__main__":
    sys.exit(main())
