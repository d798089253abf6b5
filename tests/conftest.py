"""Tests run on Warp's CPU device by default; MOTIONGS_TEST_DEVICE=cuda:0 runs them on a GPU."""

import os

import pytest
import torch

from motiongs import warp_bridge

DEVICE = os.environ.get("MOTIONGS_TEST_DEVICE", "cpu")


@pytest.fixture(scope="session", autouse=True)
def _warp():
    warp_bridge.init()


@pytest.fixture
def device() -> torch.device:
    return torch.device(DEVICE)


@pytest.fixture
def rng(request) -> torch.Generator:
    """A generator seeded fresh for every test run (the seed is printed on failure)."""
    seed = int.from_bytes(os.urandom(4), "little")
    request.node.user_properties.append(("seed", seed))
    print(f"seed={seed}")
    return torch.Generator().manual_seed(seed)
