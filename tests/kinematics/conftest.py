"""Shared fixtures: the robot description and its solvers, built once per session."""

import pytest

from xr1_policy_node.kinematics import ActionCodec, ChunkSolver, RobotDescription, RobotModel
from xr1_policy_node.kinematics import names as N


@pytest.fixture(scope="session")
def desc() -> RobotDescription:
    return RobotDescription.load(N.ROBOT_YAML)


@pytest.fixture(scope="session")
def model(desc: RobotDescription) -> RobotModel:
    return RobotModel(desc)


@pytest.fixture(scope="session")
def codec(desc: RobotDescription, model: RobotModel) -> ActionCodec:
    return ActionCodec(desc, model)


@pytest.fixture(scope="session")
def solver(desc: RobotDescription, model: RobotModel) -> ChunkSolver:
    return ChunkSolver(desc, model)
