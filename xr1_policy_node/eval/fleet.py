"""`python -m xr1_policy_node.eval.fleet`: xr1_policy_node/sim_loop/eval/fleet.py."""

import sys

from xr1_policy_node.sim_loop.eval.fleet import main

if __name__ == "__main__":
    sys.exit(main())
