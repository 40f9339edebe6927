"""`python -m xr1_policy_node.eval.flow_spread`: xr1_policy_node/sim_loop/eval/flow_spread.py."""

import sys

from xr1_policy_node.sim_loop.eval.flow_spread import main

if __name__ == "__main__":
    sys.exit(main())
