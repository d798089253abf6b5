"""PSNR and SSIM against float64 numpy oracles and known cases."""

import math

import numpy as np
import pytest
import torch

from motiongs.eval.image_metrics import gaussian_window, psnr, psnr_per_image, ssim, ssim_map, ssim_per_image


def _img(rng, shape, device):
    return torch.rand(shape, generator=rng, dtype=torch.float32).to(device)


def _window_sum(z: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sum_{dy,dx} w[dy, dx] z[y + dy - r, x + dx - r], zeros outside z: a plain 2D correlation."""
    r = w.shape[0] // 2
    zp = np.pad(z, r)
    out = np.zeros_like(z)
    for dy in range(w.shape[0]):
        for dx in range(w.shape[1]):
            out += w[dy, dx] * zp[dy:dy + z.shape[0], dx:dx + z.shape[1]]
    return out


def _ssim_oracle(x: np.ndarray, y: np.ndarray) -> float:
    """SSIM the 3DGS way in float64: per channel, full 11x11 Gaussian (sigma 1.5), zeros outside."""
    ax = np.arange(11) - 5.0
    g = np.exp(-(ax ** 2) / (2 * 1.5 ** 2))
    g /= g.sum()
    w = np.outer(g, g)
    f = lambda z: _window_sum(z, w)
    maps = []
    for c in range(x.shape[-1]):
        a, b = x[..., c].astype(np.float64), y[..., c].astype(np.float64)
        ma, mb = f(a), f(b)
        va, vb, cab = f(a * a) - ma ** 2, f(b * b) - mb ** 2, f(a * b) - ma * mb
        c1, c2 = 0.01 ** 2, 0.03 ** 2
        maps.append((2 * ma * mb + c1) * (2 * cab + c2) / ((ma ** 2 + mb ** 2 + c1) * (va + vb + c2)))
    return float(np.mean(maps))


def test_psnr_matches_definition_per_image_then_mean(rng, device):
    a, b = _img(rng, (3, 9, 13, 3), device), _img(rng, (3, 9, 13, 3), device)
    b[1] = a[1] + 0.01  # one near-perfect image: a pooled MSE would hide it, the per-image mean must not
    an, bn = a.cpu().double().numpy(), b.cpu().double().numpy()
    per = [10 * math.log10(1.0 / np.mean((an[i] - bn[i]) ** 2)) for i in range(3)]
    np.testing.assert_allclose(psnr_per_image(a, b).cpu().numpy(), per, rtol=1e-6)
    assert psnr(a, b) == pytest.approx(np.mean(per), rel=1e-6)
    pooled = 10 * math.log10(1.0 / np.mean((an - bn) ** 2))
    assert abs(psnr(a, b) - pooled) > 1.0


def test_psnr_of_a_uniform_error_and_identical_images(rng, device):
    a = _img(rng, (8, 8, 3), device) * 0.5
    assert psnr(a + 0.1, a) == pytest.approx(20.0, abs=1e-4)  # mse 0.01
    assert psnr(a, a) >= 100.0  # finite, huge


def test_psnr_gt_positive_only_ignores_black_ground_truth(rng, device):
    gt = _img(rng, (10, 10, 3), device) * 0.5 + 0.25
    gt[:5] = 0.0
    img = gt + 0.1
    img[:5] = 1.0  # wrong everywhere gt is black: ignored by the masked PSNR only
    assert psnr(img, gt, gt_positive_only=True) == pytest.approx(20.0, abs=1e-4)
    assert psnr(img, gt) < 10.0


def test_ssim_matches_float64_oracle(rng, device):
    a = _img(rng, (2, 17, 23, 3), device)
    b = (a + 0.2 * _img(rng, (2, 17, 23, 3), device) - 0.1).clamp(0, 1)
    want = [_ssim_oracle(a[i].cpu().numpy(), b[i].cpu().numpy()) for i in range(2)]
    np.testing.assert_allclose(ssim_per_image(a, b).cpu().numpy(), want, atol=2e-6)
    assert ssim(a, b) == pytest.approx(np.mean(want), abs=2e-6)
    # float64 input runs in float64 and agrees to round-off
    got64 = ssim_per_image(a.double(), b.double()).cpu().numpy()
    np.testing.assert_allclose(got64, want, atol=1e-12)


def test_ssim_known_cases(rng, device):
    a = _img(rng, (12, 12, 3), device)
    assert ssim(a, a) == pytest.approx(1.0, abs=1e-6)
    # constant images c and d: sigma = 0 inside, so the map is the luminance term wherever the window
    # fits; at the borders the zero padding changes the means, which the oracle reproduces. float64:
    # in float32 E[x^2] - mu^2 cancels to ~1e-8, which C2 = 9e-4 turns into ~3e-5 (as in 3DGS)
    c = torch.full((12, 12, 3), 0.3, device=device, dtype=torch.float64)
    d = torch.full((12, 12, 3), 0.6, device=device, dtype=torch.float64)
    center = ssim_map(c, d)[0, :, 5:7, 5:7]
    lum = (2 * 0.3 * 0.6 + 1e-4) / (0.3 ** 2 + 0.6 ** 2 + 1e-4)
    torch.testing.assert_close(center, torch.full_like(center, lum), atol=1e-12, rtol=0)
    assert ssim(c, d) == pytest.approx(_ssim_oracle(c.cpu().numpy(), d.cpu().numpy()), abs=1e-12)
    # anti-correlated structure drives SSIM negative
    assert ssim(a, 1.0 - a) < 0.0


def test_ssim_is_differentiable(rng, device):
    a = _img(rng, (10, 10, 3), device).requires_grad_(True)
    b = _img(rng, (10, 10, 3), device)
    (1 - ssim_map(a, b).mean()).backward()
    assert a.grad is not None and torch.isfinite(a.grad).all() and a.grad.abs().sum() > 0


def test_gaussian_window_is_normalised_and_separable():
    w = gaussian_window().double()
    assert w.shape == (11, 11) and float(w.sum()) == pytest.approx(1.0, abs=1e-6)
    assert float(w[5, 5] / w[5, 6]) == pytest.approx(math.exp(1 / (2 * 1.5 ** 2)), rel=1e-5)


def test_shape_mismatch_is_refused(device):
    with pytest.raises(ValueError, match="differ in shape"):
        psnr(torch.zeros(4, 4, 3, device=device), torch.zeros(4, 5, 3, device=device))
