"""Shared fixtures for the model tests: tiny configs, models, observations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from xr1_policy_node.model.config import XR1Config
from xr1_policy_node.model.modeling import XR1Model
from xr1_policy_node.model.observation import Observation
from xr1_policy_node.model.presets import tiny
from xr1_policy_node.model.prompt import Preprocessor, load_tokenizer

# One thread: on a shared, loaded 2-core machine OpenMP's spinning makes 2 threads far slower.
torch.set_num_threads(1)


def make_model(cfg: XR1Config, seed: int = 0, scramble: bool = True) -> XR1Model:
    """A tiny model; `scramble` scales up the DiT's output and timestep projections, whose
    0.02-std init would give velocities too small for the tests to tell apart."""
    torch.manual_seed(seed)
    model = XR1Model(cfg).eval()
    if scramble:
        gen = torch.Generator().manual_seed(seed + 1)
        ex = model.action_expert
        with torch.no_grad():
            for p in [*ex.action_output_layer.parameters(), *ex.t_projector.parameters()]:
                p.copy_(torch.randn(p.shape, generator=gen) * 0.2)
    return model


def make_obs(cfg: XR1Config, seed: int = 0, size: tuple[int, int] = (224, 224)) -> Observation:
    rng = np.random.default_rng(seed)
    images = {c: rng.integers(0, 256, (*size, 3), dtype=np.uint8) for c in cfg.cameras}
    return Observation(images=images, state=rng.uniform(-1, 1, cfg.state_dim).astype(np.float32))


@pytest.fixture(scope="session")
def tokenizer():
    return load_tokenizer()


@pytest.fixture(scope="session")
def cfg() -> XR1Config:
    return tiny()


@pytest.fixture(scope="session")
def pre(cfg, tokenizer) -> Preprocessor:
    return Preprocessor(cfg, tokenizer)


@pytest.fixture(scope="session")
def model(cfg) -> XR1Model:
    return make_model(cfg)
