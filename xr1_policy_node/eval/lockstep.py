"""`python -m xr1_policy_node.eval.lockstep`: xr1_policy_node/sim_loop/eval/lockstep.py."""

import sys

from xr1_policy_node.sim_loop.eval.lockstep import main

if __name__ == "__main__":
    sys.exit(main())
