"""The saved renders of a run (motiongs/slam/outputs.py): the share of each render's pixels the map
leaves empty, reported per eval frame in metrics.json (render_empty_per_frame)."""

from types import SimpleNamespace

import pytest
import torch

from motiongs.gaussians import GaussianMap
from motiongs.slam.config import Config
from motiongs.slam.outputs import render_frame

W, H = 20, 12  # not multiples of the 16-pixel tile


def fake_run(gmap: GaussianMap, device: torch.device, cfg: Config | None = None, width: int = W) -> SimpleNamespace:
    """What render_frame reads of a finished run: frame 0 at the identity pose, looking down +z, mapped at
    ``width`` px across (W: full size)."""
    K = torch.tensor([[20.0, 0.0, W / 2], [0.0, 20.0, H / 2], [0.0, 0.0, 1.0]], device=device)
    record = SimpleNamespace(mid=torch.eye(4, device=device))
    return SimpleNamespace(state=SimpleNamespace(records={0: record}), full_size=(W, H), K_full=K, width=width,
                           mapper=SimpleNamespace(gmap=gmap), cfg=cfg or Config())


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


def test_a_downscaled_run_s_map_renders_at_full_size_as_it_was_fitted(device):
    """render.scale_eps2d: a map fitted at half size, rendered at full size and area-averaged back, matches
    its half-size render (the footprints it was fitted with); with eps2d 0.3 px^2 at full size its
    sub-pixel Gaussians shrink and fade. Random small Gaussians, drawn fresh."""
    from motiongs.eval.protocol import to_working_resolution
    from motiongs.slam import exposure

    g = torch.Generator().manual_seed(int(torch.randint(0, 2**31 - 1, (1,))))
    n = 40
    points = torch.cat([torch.rand(n, 2, generator=g) * 0.8 - 0.4, 1.0 + torch.rand(n, 1, generator=g)], -1)
    gmap = GaussianMap.from_points(points.to(device), torch.rand(n, 3, generator=g).to(device),
                                   (0.004 + 0.01 * torch.rand(n, generator=g)).to(device), opacity=0.9)
    cfg = Config()
    half = torch.tensor([[10.0, 0.0, W / 4], [0.0, 10.0, H / 4], [0.0, 0.0, 1.0]], device=device)
    with torch.no_grad():
        working = exposure.render_sharp(gmap, torch.eye(4, device=device), half, W // 2, H // 2, cfg)[0]
    working = working[..., :3].clamp(0, 1).cpu().numpy()
    errors = {}
    for scaled in (True, False):
        cfg.render.scale_eps2d = scaled
        full, _ = render_frame(fake_run(gmap, device, cfg, width=W // 2), 0)
        errors[scaled] = float(abs(to_working_resolution(full, 2) - working).mean())
    assert exposure.eps2d_at(cfg, 2.0) == cfg.render.eps2d  # off: the same at every size
    cfg.render.scale_eps2d = True
    assert exposure.eps2d_at(cfg, 2.0) == 4 * cfg.render.eps2d
    assert exposure.raster_kwargs(cfg, 2.0)["eps2d"] == 4 * cfg.render.eps2d
    assert errors[True] < 0.5 * errors[False], errors
