"""The saved renders of a run (motiongs/slam/outputs.py): the share of each render's pixels the map
leaves empty, reported per eval frame in metrics.json (render_empty_per_frame)."""

from types import SimpleNamespace

import pytest
import torch

from motiongs.gaussians import GaussianMap
from motiongs.slam.config import Config
from motiongs.slam.outputs import render_frame

W, H = 20, 12  # not multiples of the 16-pixel tile


def fake_run(gmap: GaussianMap, device: torch.device) -> SimpleNamespace:
    """What render_frame reads of a finished run: frame 0 at the identity pose, looking down +z."""
    K = torch.tensor([[20.0, 0.0, W / 2], [0.0, 20.0, H / 2], [0.0, 0.0, 1.0]], device=device)
    record = SimpleNamespace(mid=torch.eye(4, device=device))
    return SimpleNamespace(state=SimpleNamespace(records={0: record}), full_size=(W, H), K_full=K,
                           mapper=SimpleNamespace(gmap=gmap), cfg=Config())


def test_empty_map_renders_all_empty(device):
    image, empty = render_frame(fake_run(GaussianMap.empty(device), device), 0)
    assert image.shape == (H, W, 3) and float(abs(image).max()) == 0.0
    assert empty == 1.0


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_empty_share_is_the_uncovered_half(device, side):
    """Opaque Gaussians filling one half of the view (x > 0 or x < 0 in the camera frame, beyond the
    Gaussians' footprint a column's margin): the other half is empty, the filled half is not."""
    ys, xs = torch.meshgrid(torch.linspace(-0.35, 0.35, 8), torch.linspace(0.05, 0.6, 8), indexing="ij")
    points = torch.stack([side * xs.flatten(), ys.flatten(), torch.full((64,), 1.0)], -1).to(device)
    gmap = GaussianMap.from_points(points, torch.full((64, 3), 0.5, device=device),
                                   torch.full((64,), 0.05, device=device), opacity=0.99)
    image, empty = render_frame(fake_run(gmap, device), 0)
    filled = image[..., 0] > 0.25  # the render's grey where the map is opaque
    left, right = filled[:, : W // 2 - 1], filled[:, W // 2 + 1:]
    covered, bare = (right, left) if side > 0 else (left, right)
    assert covered.mean() > 0.9 and bare.mean() == 0.0
    assert 0.4 < empty < 0.6
    assert abs(empty - (1.0 - filled.mean())) <= 1.0 / W + 1e-6  # alpha and colour agree to a column
