"""`python -m xr1_policy_node.eval` (what `make eval` runs): xr1_policy_node/sim_loop/eval/."""

import sys

from xr1_policy_node.sim_loop.eval.__main__ import main

if __name__ == "__main__":
    sys.exit(main())
