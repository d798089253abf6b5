"""LPIPS-Alex: offline weights, known cases, and agreement with the `lpips` package on the same arrays."""

import importlib
import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from motiongs.eval import lpips as L

needs_weights = pytest.mark.skipif(not L.available(), reason=f"{L.WEIGHTS} not built (tools/convert_lpips.py)")

SHAPES = {
    "features.0.weight": (64, 3, 11, 11), "features.3.weight": (192, 64, 5, 5),
    "features.6.weight": (384, 192, 3, 3), "features.8.weight": (256, 384, 3, 3),
    "features.10.weight": (256, 256, 3, 3), "features.0.bias": (64,), "features.3.bias": (192,),
    "features.6.bias": (384,), "features.8.bias": (256,), "features.10.bias": (256,),
    "lin0.weight": (1, 64, 1, 1), "lin1.weight": (1, 192, 1, 1), "lin2.weight": (1, 384, 1, 1),
    "lin3.weight": (1, 256, 1, 1), "lin4.weight": (1, 256, 1, 1),
}


def _pair(rng, device, h=48, w=64):
    a = torch.rand((h, w, 3), generator=rng).to(device)
    return a, (a + 0.1 * torch.randn((h, w, 3), generator=rng).to(device)).clamp(0, 1)


@needs_weights
def test_weight_file_loads_without_pickle_and_has_alexnet_lpips_shapes():
    with np.load(L.WEIGHTS, allow_pickle=False) as z:
        got = {k: z[k].shape for k in z.files}
        assert all(z[k].dtype == np.float32 for k in z.files)
        assert all((z[k] >= 0).all() for k in z.files if k.startswith("lin"))  # LPIPS clamps lin to >= 0
    assert got == SHAPES


@needs_weights
def test_identical_images_score_zero_and_noise_increases_distance(rng, device):
    a, _ = _pair(rng, device)
    assert L.lpips(a, a) == pytest.approx(0.0, abs=1e-7)
    noise = torch.randn(a.shape, generator=rng).to(device)
    d = [L.lpips((a + s * noise).clamp(0, 1), a) for s in (0.02, 0.1, 0.4)]
    assert 0 < d[0] < d[1] < d[2]


@needs_weights
def test_batch_scores_each_pair(rng, device):
    a, b = _pair(rng, device)
    c, e = _pair(rng, device)
    per = L.lpips_per_image(torch.stack([a, c]), torch.stack([b, e]))
    torch.testing.assert_close(per, torch.stack([L.lpips_per_image(a, b)[0], L.lpips_per_image(c, e)[0]]))


@needs_weights
def test_float64_and_float32_agree(rng, device):
    a, b = _pair(rng, device)
    d32, d64 = L.lpips_per_image(a, b), L.lpips_per_image(a.double(), b.double())
    assert d32.dtype == torch.float32 and d64.dtype == torch.float64
    assert float(d32) == pytest.approx(float(d64), rel=1e-5, abs=1e-7)


@needs_weights
def test_matches_an_independent_float64_computation(rng):
    """The same distance written out per layer in float64 numpy-style torch, channels-last."""
    a, b = _pair(rng, "cpu", 40, 36)
    with np.load(L.WEIGHTS, allow_pickle=False) as z:
        w = {k: torch.from_numpy(z[k]).double() for k in z.files}
    F = torch.nn.functional

    def feats(x):
        x = (2 * x.double() - 1).permute(2, 0, 1)[None]
        f64 = torch.float64
        x = (x - torch.tensor([-0.030, -0.088, -0.188], dtype=f64).view(1, 3, 1, 1)) / torch.tensor(
            [0.458, 0.448, 0.450], dtype=f64).view(1, 3, 1, 1)
        out = []
        x = F.relu(F.conv2d(x, w["features.0.weight"], w["features.0.bias"], stride=4, padding=2))
        out.append(x)
        x = F.relu(F.conv2d(F.max_pool2d(x, 3, 2), w["features.3.weight"], w["features.3.bias"], padding=2))
        out.append(x)
        x = F.relu(F.conv2d(F.max_pool2d(x, 3, 2), w["features.6.weight"], w["features.6.bias"], padding=1))
        out.append(x)
        x = F.relu(F.conv2d(x, w["features.8.weight"], w["features.8.bias"], padding=1))
        out.append(x)
        out.append(F.relu(F.conv2d(x, w["features.10.weight"], w["features.10.bias"], padding=1)))
        return out

    total = 0.0
    for j, (fa, fb) in enumerate(zip(feats(a), feats(b))):
        fa = fa[0].permute(1, 2, 0)  # [h, w, C]
        fb = fb[0].permute(1, 2, 0)
        na = fa / (fa.norm(dim=-1, keepdim=True) + 1e-10)
        nb = fb / (fb.norm(dim=-1, keepdim=True) + 1e-10)
        total += float((((na - nb) ** 2) @ w[f"lin{j}.weight"].flatten()).mean())
    assert L.lpips(a, b) == pytest.approx(total, rel=1e-5)
    assert L.lpips(a.double(), b.double()) == pytest.approx(total, rel=1e-12)


def test_missing_weights_raise_a_clear_error(tmp_path, rng):
    a, b = _pair(rng, "cpu")
    with pytest.raises(L.LPIPSUnavailable, match="not found.*convert_lpips"):
        L.lpips(a, b, weights=tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.zeros(3, np.float32))
    with pytest.raises(L.LPIPSUnavailable, match="lacks features.0.weight"):
        L.lpips(a, b, weights=bad)


def test_too_small_images_are_refused(rng):
    with pytest.raises(ValueError, match="at least 31"):
        L.lpips_per_image(torch.zeros(20, 40, 3), torch.zeros(20, 40, 3))


@pytest.fixture
def reference_lpips(monkeypatch):
    """The `lpips` package (installed --no-deps) with its AlexNet trunk built from our arrays.

    lpips imports torchvision only to fetch ImageNet AlexNet from a hub; a stand-in module hands it a
    torchvision-layout `features` stack filled from the npz, so its own linear layers (from its wheel)
    and its own forward pass are what we compare against.
    """
    if importlib.util.find_spec("lpips") is None:
        pytest.skip("the lpips package is not installed")
    nn = torch.nn
    with np.load(L.WEIGHTS, allow_pickle=False) as z:
        arrays = {k: torch.from_numpy(z[k]) for k in z.files}

    def alexnet(*args, **kwargs):
        f = nn.Sequential(
            nn.Conv2d(3, 64, 11, 4, 2), nn.ReLU(True), nn.MaxPool2d(3, 2), nn.Conv2d(64, 192, 5, padding=2),
            nn.ReLU(True), nn.MaxPool2d(3, 2), nn.Conv2d(192, 384, 3, padding=1), nn.ReLU(True),
            nn.Conv2d(384, 256, 3, padding=1), nn.ReLU(True), nn.Conv2d(256, 256, 3, padding=1), nn.ReLU(True),
            nn.MaxPool2d(3, 2),
        )
        f.load_state_dict({k[len("features."):]: v for k, v in arrays.items() if k.startswith("features.")})
        return types.SimpleNamespace(features=f)

    tv = types.ModuleType("torchvision")
    tv.models = types.SimpleNamespace(alexnet=alexnet)
    tv.__version__ = "0.0"
    monkeypatch.setitem(sys.modules, "torchvision", tv)
    monkeypatch.setitem(sys.modules, "torchvision.models", tv.models)
    if importlib.util.find_spec("tqdm") is None:
        monkeypatch.setitem(sys.modules, "tqdm", types.SimpleNamespace(tqdm=lambda x, *a, **k: x))
    for name in [m for m in sys.modules if m == "lpips" or m.startswith("lpips.")]:
        monkeypatch.delitem(sys.modules, name)
    lp = importlib.import_module("lpips")
    model = lp.LPIPS(net="alex", version="0.1", verbose=False).eval()
    yield lp, model
    for name in [m for m in sys.modules if m == "lpips" or m.startswith("lpips.")]:
        del sys.modules[name]


@needs_weights
def test_agrees_with_the_lpips_package(reference_lpips, rng):
    lp, model = reference_lpips
    # its linear layers, read from its own wheel, are ours bit for bit
    wheel = Path(lp.__file__).parent / "weights" / "v0.1" / "alex.pth"
    state = torch.load(wheel, map_location="cpu", weights_only=True)
    with np.load(L.WEIGHTS, allow_pickle=False) as z:
        for j in range(5):
            np.testing.assert_array_equal(state[f"lin{j}.model.1.weight"].numpy(), z[f"lin{j}.weight"])
    for h, w in ((64, 64), (45, 77)):
        a, b = _pair(rng, "cpu", h, w)
        to_nchw = lambda x: x.permute(2, 0, 1)[None] * 2 - 1
        with torch.no_grad():
            want = float(model(to_nchw(a), to_nchw(b)))
        assert L.lpips(a, b) == pytest.approx(want, abs=1e-5, rel=1e-5)
