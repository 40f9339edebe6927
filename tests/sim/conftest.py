"""Shared fixtures of the sim tests."""

from __future__ import annotations

import pytest

from sim_bridge.config import SimConfig
from sim_bridge.sim import SimCore


@pytest.fixture
def cfg() -> SimConfig:
    return SimConfig(cameras_enabled=False)


@pytest.fixture
def sim(cfg: SimConfig) -> SimCore:
    return SimCore(cfg)

