"""Sim-in-the-loop evaluation of a policy checkpoint served by the policy node (issue 8)."""
