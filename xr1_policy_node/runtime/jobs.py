"""The work the inference worker does, independent of where it runs (process or thread).

``infer``: re-express the committed prefix relative to the new observation's state, run the
policy, reject non-finite output, and solve IK for the whole chunk (so the control process only
interpolates; not for a request with solve_ik=False: the inference role leaves IK to its
executor). ``solve``: IK only, for the executor role that receives raw chunks over DDS.
``infer_batch``: ``infer`` for several robots at once (the fleet role), one model pass where
the policy has ``infer_batch``; every item gets its own result, a bad item its own fault.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PolicySpec:
    """How the worker builds its policy. Exactly one of checkpoint / scripted is used."""

    robot_description: str
    checkpoint: str = ""
    # Name of a scripted policy (runtime/scripted_policy.py), for runtime tests and benches.
    scripted: str = ""
    # Extra seconds slept after each inference: emulates a slower accelerator.
    extra_delay_s: float = 0.0
    # Solve IK only (executor role): no policy is loaded.
    solve_only: bool = False
    # torch intra-op threads for inference (0: torch's default).
    torch_threads: int = 1
    # Niceness the worker process adds to itself (process worker only).
    nice: int = 0
    # torch device ("auto": CUDA when available) and weights dtype ("": the checkpoint's).
    device: str = "auto"
    dtype: str = ""


@dataclass(frozen=True)
class InferRequest:
    request_id: int
    episode_id: int
    stamp: float  # observation stamp [s]
    q: np.ndarray  # observation joint positions (n,)
    images: dict[str, np.ndarray]
    instruction: str
    warm_q: np.ndarray  # IK warm start (commanded joints now)
    prefix_actions: np.ndarray | None = None  # (P, D) in the old chunk's reference frame
    prefix_reference_q: np.ndarray | None = None
    # False in the inference role of a split pair: its executor solves IK, once.
    solve_ik: bool = True
    # Solve the first plan_first steps, answer, then solve the rest (0: all before answering):
    # the steps due first leave without waiting for IK of the whole chunk.
    plan_first: int = 0
    # camera key -> frame seq, when the worker keeps the images itself (images is {} then)
    frames: dict[str, int] | None = None


@dataclass(frozen=True)
class SolveRequest:
    request_id: int
    episode_id: int
    stamp: float
    actions: np.ndarray  # (H, D), relative to reference_q
    reference_q: np.ndarray
    warm_q: np.ndarray


@dataclass(frozen=True)
class BatchRequest:
    """InferRequests of several robots (the fleet role), answered by one model pass."""

    items: tuple[InferRequest, ...]


@dataclass(frozen=True)
class JobResult:
    request_id: int
    episode_id: int
    stamp: float
    error: str = ""  # fault code ("model_nan", "model_error", "ik_error"); "" when fine
    detail: str = ""
    actions: np.ndarray | None = None  # (H, D) raw chunk (relative to q)
    reference_q: np.ndarray | None = None
    positions: np.ndarray | None = None  # (H, n) joint targets in robot joint order
    base_twist: np.ndarray | None = None  # (H, 3)
    clamps: int = 0
    prefix_length: int = 0
    timings: dict[str, float] = field(default_factory=dict)  # seconds
    # A plan in two answers: the first has rows 0..k-1 (complete False), the second
    # (first_row k) the rest of `positions`; errors and whole plans come complete.
    first_row: int = 0
    complete: bool = True


@dataclass(frozen=True)
class BatchResult:
    """One JobResult per item of a BatchRequest, in its order."""

    results: tuple[JobResult, ...]


class JobRunner:
    """Owns the policy, codec and solver of one worker; every call returns a JobResult."""

    def __init__(self, spec: PolicySpec) -> None:
        from xr1_policy_node.kinematics import RobotDescription
        from xr1_policy_node.kinematics.chunk_solver import ChunkSolver
        from xr1_policy_node.kinematics.codec import ActionCodec

        self._spec = spec
        self.desc = RobotDescription.load(spec.robot_description)
        self._codec = ActionCodec(self.desc)
        self._solver = ChunkSolver(self.desc)
        self._policy = None
        self._rest = None  # (request, plan, first_row, clamps so far): steps still to solve
        self.source = "solver"
        # What the controller needs to know about the policy (horizon, trained prefix budget).
        self.info: dict[str, float] = {}
        if spec.solve_only:
            return
        # Imported at start-up, not on the first inference; a scripted policy needs no torch
        # (the model package imports each name on first use).
        from xr1_policy_node.model import Observation

        self._observation_type = Observation
        if spec.scripted:
            from xr1_policy_node.runtime.scripted_policy import make_scripted_policy

            self._policy = make_scripted_policy(spec.scripted, self.desc)
            self.source = f"scripted:{spec.scripted}"
        else:
            from xr1_policy_node.model.checkpoint_config import load_config

            load_config(spec.checkpoint)  # a wrong path or config fails now, before torch loads
            import torch

            from xr1_policy_node.model import Policy
            from xr1_policy_node.model.checkpoint import converted_for

            if spec.torch_threads > 0:
                torch.set_num_threads(spec.torch_threads)
            self._policy = Policy.from_checkpoint(spec.checkpoint, device=_torch_device(spec.device),
                                                  dtype=spec.dtype or None)
            self.source = str(spec.checkpoint).rstrip("/").split("/")[-1] or "checkpoint"
            pc = self._policy.cfg
            if pc.action_dim != self.desc.action_layout.dim:
                made_for = converted_for(spec.checkpoint)
                hint = f"; it was converted for {made_for}: --set robot_description={made_for}" \
                    if made_for else ""
                raise ValueError(f"checkpoint action_dim {pc.action_dim} != robot action layout "
                                 f"dim {self.desc.action_layout.dim} ({self.desc.yaml_path}){hint}")
            state_dim = self._codec.state_dim
            if pc.state_dim != state_dim:
                raise ValueError(f"checkpoint state_dim {pc.state_dim} != robot state layout "
                                 f"dim {state_dim} ({self.desc.yaml_path})")
            # action_rate_hz: the rate its chunks were trained at (0: unknown; node_base checks it)
            self.info = {"horizon": int(pc.chunk_size), "max_prefix": int(pc.max_prefix),
                         "action_rate_hz": float(pc.action_rate_hz)}

    def infer(self, req: InferRequest) -> JobResult:
        assert self._policy is not None, "infer on a solve-only worker"
        t0 = time.perf_counter()
        obs, prefix = self._prepare(req)
        t1 = time.perf_counter()
        try:
            out = self._policy.infer(obs, req.instruction, prefix=prefix)
        except Exception as e:
            return _model_failure(req, e)
        if self._spec.extra_delay_s > 0:
            time.sleep(self._spec.extra_delay_s)
        return self._finish(req, out, prefix, t1 - t0, time.perf_counter() - t1)

    def infer_batch(self, reqs: list[InferRequest]) -> list[JobResult]:
        """One result per request, in order. One model pass (Policy.infer_batch) where the
        policy has one and there is more than one request; else `infer` one by one. A batch
        the policy refuses (ValueError: one bad item) is served one by one, so that only the
        bad item faults."""
        assert self._policy is not None, "infer on a solve-only worker"
        # A batch answers whole joint plans: the rest of a plan follows one answer only.
        reqs = [dataclasses.replace(r, plan_first=0) for r in reqs]
        batch = getattr(self._policy, "infer_batch", None)
        if batch is None or len(reqs) == 1:
            return [self.infer(r) for r in reqs]
        t0 = time.perf_counter()
        prepared = [self._prepare(r) for r in reqs]
        t1 = time.perf_counter()
        try:
            outs = batch([obs for obs, _ in prepared], [r.instruction for r in reqs],
                         [prefix for _, prefix in prepared])
        except ValueError:
            return [self.infer(r) for r in reqs]
        except Exception as e:
            return [_model_failure(r, e) for r in reqs]
        if self._spec.extra_delay_s > 0:
            time.sleep(self._spec.extra_delay_s)
        t2 = time.perf_counter()
        return [_model_failure(r, out) if isinstance(out, Exception)
                else self._finish(r, out, prefix, t1 - t0, t2 - t1)
                for r, (_, prefix), out in zip(reqs, prepared, outs, strict=True)]

    def _prepare(self, req: InferRequest):
        """The policy's observation and the committed prefix re-expressed relative to the new
        observation's state."""
        prefix = None
        if req.prefix_actions is not None and len(req.prefix_actions) > 0:
            targets = self._codec.decode(req.prefix_actions, req.prefix_reference_q)
            prefix = np.asarray(self._codec.encode(targets, req.q), dtype=np.float32)
        obs = self._observation_type(images=req.images, state=self._codec.state_vector(req.q))
        return obs, prefix

    def _finish(self, req: InferRequest, out, prefix, preprocess_s: float, inference_s: float
                ) -> JobResult:
        """The policy's output checked, then IK (unless the request leaves it to its executor)."""
        actions = np.asarray(out.actions, dtype=np.float32)
        timings = {"preprocess": preprocess_s, "inference": inference_s,
                   **{f"model_{k}": float(v) for k, v in dict(out.timings).items()}}
        if actions.ndim != 2 or actions.shape[1] != self.desc.action_layout.dim:
            return JobResult(req.request_id, req.episode_id, req.stamp, error="model_error",
                             detail=f"policy returned actions of shape {actions.shape}",
                             timings=timings)
        if not np.all(np.isfinite(actions)):
            return JobResult(req.request_id, req.episode_id, req.stamp, error="model_nan",
                             detail="policy returned non-finite actions", timings=timings)
        n_prefix = 0 if prefix is None else len(prefix)
        if not req.solve_ik:
            return JobResult(req.request_id, req.episode_id, req.stamp, actions=actions,
                             reference_q=np.asarray(req.q, dtype=np.float64),
                             prefix_length=n_prefix, timings=timings)
        res = self._solve(req.request_id, req.episode_id, req.stamp, actions, req.q, req.warm_q,
                          timings, first=req.plan_first)
        return _with_prefix(res, n_prefix)

    def use_clock(self, clock) -> None:
        """A scripted policy's wave follows `clock` (an InlineWorker's fake time), not wall
        time; a model has no clock."""
        if hasattr(self._policy, "clock"):
            self._policy.clock = clock

    def reseed(self, seed: int) -> None:
        """Restart the model's noise stream (lock-step evaluation: an episode's chunks then
        depend on its own seed, not on the episodes run before it); a scripted policy has none."""
        if hasattr(self._policy, "reseed"):
            self._policy.reseed(seed)

    def finish(self) -> JobResult | None:
        """The rest of a plan the last answer left incomplete (None when there is none)."""
        if self._rest is None:
            return None
        (request_id, episode_id, stamp), plan, k, clamps = self._rest
        self._rest = None
        t0 = time.perf_counter()
        plan.advance(plan.horizon)
        jc = plan.result()
        positions = np.asarray(jc.positions[k:], dtype=np.float64)
        timings = {"ik_rest": time.perf_counter() - t0}
        if not np.all(np.isfinite(positions)):
            return JobResult(request_id, episode_id, stamp, error="ik_nan",
                             detail="IK produced non-finite joints", timings=timings)
        return JobResult(request_id, episode_id, stamp, positions=positions,
                         clamps=int(sum(jc.clamps.values())) - clamps, timings=timings,
                         first_row=k)

    def solve(self, req: SolveRequest) -> JobResult:
        actions = np.asarray(req.actions, dtype=np.float32)
        if not np.all(np.isfinite(actions)):
            return JobResult(req.request_id, req.episode_id, req.stamp, error="chunk_nan",
                             detail="chunk has non-finite actions")
        return self._solve(req.request_id, req.episode_id, req.stamp, actions, req.reference_q,
                           req.warm_q, {})

    def _solve(self, request_id: int, episode_id: int, stamp: float, actions: np.ndarray,
               reference_q: np.ndarray, warm_q: np.ndarray, timings: dict[str, float],
               first: int = 0) -> JobResult:
        from xr1_policy_node.kinematics.chunk_solver import JointChunk

        t0 = time.perf_counter()
        self._rest = None
        try:
            plan = self._solver.start(actions, np.asarray(reference_q, dtype=np.float64),
                                      np.asarray(warm_q, dtype=np.float64))
            if isinstance(plan, JointChunk):
                jc = plan
            else:
                k = first if 0 < first < plan.horizon else plan.horizon
                plan.advance(k)
                jc = plan.result()
        except Exception as e:  # a bad chunk must not kill the worker; the robot holds
            return JobResult(request_id, episode_id, stamp, error="ik_error",
                             detail=f"{type(e).__name__}: {e}", timings=timings)
        if jc.fault:
            return JobResult(request_id, episode_id, stamp, error="ik_error", detail=jc.fault,
                             timings=timings)
        complete = jc.horizon == len(actions)
        positions = np.asarray(jc.positions, dtype=np.float64)
        twist = np.asarray(jc.base_twist, dtype=np.float64)
        timings = {**timings, "ik": time.perf_counter() - t0}
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(twist))):
            return JobResult(request_id, episode_id, stamp, error="ik_nan",
                             detail="IK produced non-finite joints", timings=timings)
        clamps = int(sum(jc.clamps.values()))
        if not complete:
            self._rest = ((request_id, episode_id, stamp), plan, jc.horizon, clamps)
        return JobResult(request_id, episode_id, stamp, actions=actions,
                         reference_q=np.asarray(reference_q, dtype=np.float64),
                         positions=positions, base_twist=twist, clamps=clamps,
                         timings=timings, complete=complete)


def _model_failure(req: InferRequest, e: Exception) -> JobResult:
    """The fault of a policy that raised (or returned NonFiniteActionError for this item):
    the model is untrusted here; report it, never crash the worker."""
    if type(e).__name__ == "NonFiniteActionError":
        return JobResult(req.request_id, req.episode_id, req.stamp, error="model_nan",
                         detail=str(e))
    return JobResult(req.request_id, req.episode_id, req.stamp, error="model_error",
                     detail=f"{type(e).__name__}: {e}")


def _with_prefix(res: JobResult, prefix_length: int) -> JobResult:
    from dataclasses import replace

    return replace(res, prefix_length=prefix_length)


def _torch_device(name: str) -> str:
    """"auto" -> "cuda" when torch sees a GPU, else "cpu"; a GPU asked for but absent raises
    (the worker reports it as checkpoint_load_failed with this message)."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda"):
        index = int(name.partition(":")[2] or 0)
        if not torch.cuda.is_available() or index >= torch.cuda.device_count():
            raise RuntimeError(f"device {name!r}: torch sees {torch.cuda.device_count()} CUDA "
                               "device(s); set device to auto or cpu")
    return name
