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


def true_pose_map(tmp_path: Path, device: torch.device):
    """A 4-frame 32x24 simulated sequence and a map built at its true poses from the sharp frames
    (tools/map_at_truth.py, keyframes 0 and 2): (sequence folder, Sequence, map_at_truth's result)."""
    from motiongs.cli import main as motiongs_main
    from motiongs.data.sequence import read_sequence
    from motiongs.slam.config import load_config

    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("map_at_truth")
    seq = read_sequence(seq_dir)
    map_cfg = load_config("ablation/a0.yaml", [*tool.AT_TRUTH, "system.input=sharp", "mapping.final_refine_iters=5"])
    built = tool.map_at_truth(seq, map_cfg, device, [0, 2], [], iters=5, log=lambda m: None)
    assert len(built["map"]) > 0
    return seq_dir, seq, built


def two_keyframe_slam(tmp_path: Path, device: torch.device):
    """A SLAM on a 4-frame 32x24 demo sequence (A1, blur.n0 3) whose mapper holds keyframes 0 and 2, both at
    the identity pose, with no BA run yet."""
    from motiongs.data.sequence import read_sequence
    from motiongs.sim.demo import demo_sequence
    from motiongs.slam.config import load_config
    from motiongs.slam.system import SLAM

    seq = read_sequence(demo_sequence(tmp_path / "seq", frames=4, size=(32, 24), device=str(device)))
    slam = SLAM(seq, load_config("a1", ["mapping.init_iters=0", "blur.n0=3"]), device)
    f0, f2 = seq.frames[0], seq.frames[2]
    slam.mapper.initialise(0, slam.image(0), None, f0.t_start, f0.t_end, torch.eye(4))
    visible = torch.ones(len(slam.mapper.gmap), dtype=torch.bool, device=device)
    eye = torch.eye(4)
    slam.mapper.add_keyframe(2, slam.image(2), None, f2.t_start, f2.t_end, eye, eye, torch.zeros(2, device=device),
                             visible)
    return slam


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
