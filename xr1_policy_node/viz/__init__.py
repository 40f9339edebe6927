"""`python -m xr1_policy_node.viz`: a rerun viewer of the stack (see __main__.py)."""
