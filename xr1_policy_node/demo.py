"""`python -m xr1_policy_node.demo` (what `make demo` runs): the name users type for the demo,
which lives with the other tools that drive the sim (xr1_policy_node/sim_loop/demo.py)."""

import sys

from xr1_policy_node.sim_loop.demo import main

if __name__ == "__main__":
    sys.exit(main())
