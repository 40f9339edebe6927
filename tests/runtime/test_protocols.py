"""Every implementation of the runtime's Protocols (runtime/protocols.py) has all of their
members: live instances are checked with isinstance (runtime_checkable), the workers that
start a thread or a process by their class (every member a class attribute or method)."""

from __future__ import annotations

import typing

import pytest

from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML
from xr1_policy_node.runtime.batch_worker import BatchFront
from xr1_policy_node.runtime.chunk_intake import ChunkIntake
from xr1_policy_node.runtime.config import NodeConfig
from xr1_policy_node.runtime.inference_loop import InferenceLoop
from xr1_policy_node.runtime.inline_worker import InlineFeedWorker, InlineWorker
from xr1_policy_node.runtime.jobs import PolicySpec
from xr1_policy_node.runtime.protocols import ChunkSource, Worker, WorkerHandle
from xr1_policy_node.runtime.requests import RequestTracker
from xr1_policy_node.runtime.supervisor import WorkerSupervisor
from xr1_policy_node.runtime.worker import ProcessWorker, ThreadWorker

SPEC = PolicySpec(robot_description=str(ROBOT_YAML), scripted="wave")


def members(proto) -> set[str]:
    """The names a Protocol declares: its annotated attributes and its methods/properties."""
    names = set(typing.get_type_hints(proto))
    names |= {n for n, v in vars(proto).items()
              if not n.startswith("_") and (callable(v) or isinstance(v, property))}
    return names


@pytest.fixture(scope="module")
def inline():
    return InlineWorker(SPEC, lambda: 0.0, 0.0)


def test_the_protocols_list_what_the_runtime_uses():
    assert {"submit", "poll", "busy", "state", "info", "close"} <= members(Worker)
    assert {"generation", "fault", "policy_info", "can_submit"} <= members(WorkerHandle)
    assert {"trigger", "take", "forget", "received", "scale", "over_budget"} <= members(ChunkSource)
    # No dummy fields: the model's own timings are the InferenceLoop's, not every source's.
    assert not {"lat_pre", "lat_inf"} & members(ChunkSource)


@pytest.mark.parametrize("cls", [ProcessWorker, ThreadWorker])
def test_the_thread_and_process_workers_have_every_worker_member(cls):
    missing = {m for m in members(Worker) if not hasattr(cls, m)}
    assert not missing, f"{cls.__name__} lacks {sorted(missing)}"


def test_inline_workers_supervisors_and_batch_ports_satisfy_their_protocols(inline):
    feed = InlineFeedWorker(SPEC, lambda: 0.0, 0.0, ("ego",), (8, 8))
    assert isinstance(inline, Worker) and isinstance(feed, Worker)
    sup = WorkerSupervisor(lambda: InlineWorker(SPEC, lambda: 0.0, 0.0), 1.0, 1.0)
    port = BatchFront(sup, 0.005, 0.01).port("robot1")
    assert isinstance(sup, WorkerHandle) and isinstance(port, WorkerHandle)
    assert not isinstance(inline, WorkerHandle)  # a bare worker has no generation / fault


def test_both_chunk_sources_satisfy_the_protocol(inline):
    sup = WorkerSupervisor(lambda: inline, 1.0, 1.0)
    dim = RobotDescription.load(ROBOT_YAML).action_layout.dim
    loop = InferenceLoop(NodeConfig(), RequestTracker(sup), solve_ik=True)
    intake = ChunkIntake(RequestTracker(sup), "1", dim)
    assert isinstance(loop, ChunkSource) and isinstance(intake, ChunkSource)
    assert not hasattr(intake, "lat_pre") and not hasattr(intake, "lat_inf")
