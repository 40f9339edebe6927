"""Runtime of the xr1 policy node: plain Python, no ROS (the node files wire it to topics).

- observation.py: ObservationBuffer (latest frame per camera, joint-state history, freshness).
- instruction.py: instruction validation (size cap, strict UTF-8) from raw CDR bytes.
- jobs.py / worker.py / supervisor.py: the inference worker (own process, images through shared
  memory; a thread variant for comparison), restarted when it dies or hangs.
- scheduler.py: chunk clock, timestamp alignment of arriving chunks, splicing, prefix freeze.
- motion.py: ruckig smoothing (kinematics.Smoother / BaseSmoother) + kinematics.SafetyGuard.
- controller.py: one non-blocking tick per control period; it only wires the stages of a role
  (inference_loop / chunk_intake -> chunk_flow -> scheduler -> command_stage, with episode,
  faults, tick_clock, status_report; docs/ARCHITECTURE.md has the table; its Glossary the words).
- rt_priority.py: SCHED_FIFO for the control and callback threads, normal for inference.
- scripted_policy.py: scripted stand-in policies for tests and benchmarks.
"""
