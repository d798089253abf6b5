import numpy as np
import pytest
import torch
from plyfile import PlyData

from motiongs.errors import DataError
from motiongs.gaussians import NAMES, SH_C0, GaussianMap, quat_to_rotmat


def random_map(n, rng, device):
    r = lambda *s: torch.randn(s, generator=rng).to(device)
    return GaussianMap(r(n, 3), r(n, 4), r(n, 3) - 3, r(n), r(n, 3))


def test_ply_roundtrip_standard_layout(tmp_path, rng, device):
    g = random_map(37, rng, device)
    g.save_ply(tmp_path / "map.ply")
    ply = PlyData.read(str(tmp_path / "map.ply"))
    v = ply["vertex"]
    assert ply.byte_order == "<" and len(v) == 37
    expected = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    assert list(v.data.dtype.names) == expected
    assert all(v.data.dtype[k] == np.dtype("<f4") for k in expected)
    # logit opacity, log scales, wxyz quaternion stored raw; RGB = 0.5 + C0 f_dc
    np.testing.assert_allclose(v["opacity"], g.params["opacity_logits"].detach().cpu().numpy(), rtol=1e-6)
    np.testing.assert_allclose(v["scale_1"], g.params["log_scales"][:, 1].detach().cpu().numpy(), rtol=1e-6)
    rgb = 0.5 + SH_C0 * np.stack([v["f_dc_0"], v["f_dc_1"], v["f_dc_2"]], -1)
    np.testing.assert_allclose(rgb.clip(0), g.colors.detach().cpu().numpy(), rtol=1e-5, atol=1e-6)
    back = GaussianMap.load_ply(tmp_path / "map.ply", device)
    for n in NAMES:
        torch.testing.assert_close(back.params[n], g.params[n].detach())


def test_ply_reader_errors(tmp_path):
    with pytest.raises(DataError, match="not found"):
        GaussianMap.load_ply(tmp_path / "nope.ply")
    (tmp_path / "junk.ply").write_text("hello")
    with pytest.raises(DataError, match="junk.ply: not a readable PLY"):
        GaussianMap.load_ply(tmp_path / "junk.ply")
    from plyfile import PlyElement
    pts = np.zeros(3, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    PlyData([PlyElement.describe(pts, "vertex")]).write(str(tmp_path / "points.ply"))
    with pytest.raises(DataError, match="missing vertex properties f_dc_0"):
        GaussianMap.load_ply(tmp_path / "points.ply")


def test_append_and_keep_move_adam_moments(rng, device):
    g = random_map(10, rng, device)
    opt = g.optimizer({n: 0.01 for n in NAMES})
    (g.means.square().sum() + g.colors.sum()).backward()
    opt.step()
    before = opt.state[g.params["means"]]["exp_avg"].clone()
    g.append(random_map(4, rng, device), opt)
    assert len(g) == 14 and g.grad_accum.shape == (14,)
    state = opt.state[g.params["means"]]
    torch.testing.assert_close(state["exp_avg"][:10], before)
    assert state["exp_avg"][10:].abs().sum() == 0
    mask = torch.zeros(14, dtype=torch.bool, device=device)
    mask[[1, 3, 12]] = True
    g.keep(mask, opt)
    assert len(g) == 3
    torch.testing.assert_close(opt.state[g.params["means"]]["exp_avg"][:2], before[[1, 3]])
    assert opt.param_groups[0]["params"][0] is g.params["means"]
    g.means.sum().backward()  # the new leaves are still optimisable
    opt.step()


def test_densify_clone_split_prune(rng, device):
    g = random_map(6, rng, device)
    with torch.no_grad():
        g.params["log_scales"][:] = np.log(0.001)
        g.params["log_scales"][2:4] = np.log(0.1)  # large: split
        g.params["opacity_logits"][:] = 3.0
        g.params["opacity_logits"][5] = -6.0  # transparent: pruned
    grad = torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0, 0.0], device=device)  # 0 clones, 2 splits
    g.accumulate_grad(grad, torch.ones(6, dtype=torch.bool, device=device))
    parent_mean = g.means[2].detach().clone()
    n_clone, n_split, n_pruned, keep = g.densify_and_prune(0.5, extent=1.0, split_scale=0.01, prune_opacity=0.05,
                                                     prune_scale=10.0, max_gaussians=100, generator=rng)
    assert (n_clone, n_split, n_pruned) == (1, 1, 2)  # pruned: the split parent and the transparent one
    assert len(g) == 6 + 1 + 2 - 2 and keep.tolist() == [True, True, False, True, True, False, True, True, True]
    s = g.scales.detach()
    children = torch.isclose(s.max(-1).values, torch.tensor(0.1 / 1.6, device=device))
    assert int(children.sum()) == 2
    # children are drawn around the parent (within 5 sigma)
    assert ((g.means[children].detach() - parent_mean).norm(dim=-1) < 5 * 0.1 * np.sqrt(3)).all()
    assert g.grad_accum.abs().sum() == 0


def test_quat_to_rotmat_is_rotation(rng):
    R = quat_to_rotmat(torch.randn(20, 4, generator=rng, dtype=torch.float64))
    torch.testing.assert_close(R @ R.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(20, 3, 3))
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(20, dtype=torch.float64))
