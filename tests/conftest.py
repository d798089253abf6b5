"""Tests run on Warp's CPU device by default; MOTIONGS_TEST_DEVICE=cuda:0 runs them on a GPU."""

import importlib.util
import os
from pathlib import Path

import pytest
import torch

from motiongs import warp_bridge

DEVICE = os.environ.get("MOTIONGS_TEST_DEVICE", "cpu")
TOOLS = Path(__file__).resolve().parents[1] / "tools"


def load_tool(name: str):
    """A script of tools/ (not a package) as a module, for testing its functions."""
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session", autouse=True)
def _warp():
    warp_bridge.init()


@pytest.fixture
def device() -> torch.device:
    return torch.device(DEVICE)


@pytest.fixture
def rng(request) -> torch.Generator:
    """A generator seeded fresh for every test run (the seed is printed on failure).

    MOTIONGS_TEST_SEED=N replays a printed seed (or sweeps seeds from a shell loop).
    """
    replay = os.environ.get("MOTIONGS_TEST_SEED")
    seed = int(replay) if replay else int.from_bytes(os.urandom(4), "little")
    request.node.user_properties.append(("seed", seed))
    print(f"seed={seed}")
    return torch.Generator().manual_seed(seed)
