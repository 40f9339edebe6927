"""Entry point: `python -m xr1_msgs_py topic ...` (see xr1_msgs_py.cli)."""

import sys

from xr1_msgs_py.cli import main

if __name__ == "__main__":
    sys.exit(main())
