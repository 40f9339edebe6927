"""The sim in the loop: the tools that drive `sim_bridge` with the policy or an expert.

Demonstration recording and the experts that make it (`record.py`, `expert_markov.py`,
`expert_linear.py`), the evaluation of a checkpoint (`eval/`) and the demo (`demo.py`). They sit
above both the sim and the policy node: nothing else in `xr1_policy_node` imports them, except
the `python -m` names users type (`xr1_policy_node.demo`, `.eval`, `.data record`), and nothing
else in `xr1_policy_node` imports `sim_bridge` (docs/ARCHITECTURE.md, `lint-imports`).
"""
