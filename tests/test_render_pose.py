"""Pose gradients: d loss / d viewmats of the Warp path and of the reference against central finite
differences of the float64 reference, along random left perturbations V <- exp(eps xi^) V."""

import pytest
import torch
from test_render_common import GRAD_REL_TOL, call, hat, random_scene

from motiongs import reference, render

STEP = 1e-6  # float64: round-off ~1e-10 relative; the image shifts ~1e-5 px, so thresholds are not crossed


@pytest.mark.parametrize("sh_degree,render_mode", [(None, "RGB"), (3, "RGB+ED"), (None, "D")])
def test_viewmat_gradient_matches_finite_differences(rng, device, sh_degree, render_mode):
    # a scene where a Gaussian sits at a cutoff breaks the difference quotient in most directions
    # (below); such a draw says nothing about the gradient, so up to three scenes are drawn
    for _ in range(3):
        if _check_viewmat_gradient(rng, device, sh_degree, render_mode):
            return
    raise AssertionError("too many random directions cross a rasterizer cutoff in three scenes")


def _check_viewmat_gradient(rng, device, sh_degree, render_mode) -> bool:
    """Compare the pose gradients on one random scene; False when fewer than three directions have a
    finite difference that converges (the scene is not usable)."""
    w, h, n_cams = 20, 14, 2
    scene = random_scene(rng, 25, n_cams, w, h, device, sh_degree=sh_degree)
    kw = dict(sh_degree=sh_degree, render_mode=render_mode, backgrounds=None)
    x = 4 if render_mode == "RGB+ED" else (1 if render_mode == "D" else 3)
    wr = torch.rand(n_cams, h, w, x, generator=rng, dtype=torch.float64).to(device)
    wa = torch.rand(n_cams, h, w, 1, generator=rng, dtype=torch.float64).to(device)

    def loss(fn, viewmats):
        renders, alphas, _ = call(fn, scene | {"viewmats": viewmats}, w, h, **kw)
        return (renders.double() * wr).sum() + (alphas.double() * wa).sum()

    grads = {}
    for name, fn in (("warp", render.rasterization), ("reference", reference.rasterization)):
        v = scene["viewmats"].clone().requires_grad_()
        loss(fn, v).backward()
        grads[name] = v.grad
    def central_difference(xi, step):
        plus = torch.linalg.matrix_exp(step * hat(xi)) @ scene["viewmats"]
        minus = torch.linalg.matrix_exp(-step * hat(xi)) @ scene["viewmats"]
        return (loss(reference.rasterization, plus) - loss(reference.rasterization, minus)) / (2 * step)

    xis = torch.randn(6, n_cams, 6, generator=rng, dtype=torch.float64).to(device)
    fd, analytic = [], {k: [] for k in grads}
    with torch.no_grad():
        for xi in xis:
            # If some Gaussian sits within the step of the alpha >= 1/255 or T > 1e-4 cutoff, the
            # difference quotient measures that jump, which grows as 1/step (about 1 draw in 25 had one).
            # So the step shrinks by 4 until two successive quotients agree to round-off; a direction
            # where none do is left out.
            quotients = [central_difference(xi, STEP / 4**i) for i in range(4)]
            agreed = [b for a, b in zip(quotients, quotients[1:]) if (a - b).abs() <= 1e-6 * (b.abs() + 1.0)]
            if not agreed:
                continue
            d_view = hat(xi) @ scene["viewmats"]  # d/d eps of exp(eps xi^) V at eps = 0
            fd.append(agreed[0])
            for k, g in grads.items():
                analytic[k].append((g * d_view).sum())
    if len(fd) < 3:
        return False
    fd = torch.stack(fd)
    assert fd.norm() > 0
    for k in analytic:
        err = (torch.stack(analytic[k]) - fd).norm() / fd.norm()
        assert err <= (GRAD_REL_TOL if k == "warp" else 1e-5), f"{k}: relative error {err:.3g}"
    return True
