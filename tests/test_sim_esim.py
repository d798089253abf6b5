"""The ESIM rule of motiongs.sim.esim on analytic inputs, and against a sequential per-pixel oracle."""

import math

import numpy as np
import pytest
import torch

from motiongs.sim.esim import EventSimulator, log_luminance
from motiongs.sim.params import EventParams


def _sim(device, width=1, height=1, seed=0, **kw) -> EventSimulator:
    params = EventParams(**{"threshold_sigma": 0.0, "refractory_s": 0.0, **kw})
    return EventSimulator(params, width, height, device, np.random.default_rng(seed))


def _run(sim, levels, times):
    """levels [T, P] float64, times [T]: reset at the first, step through the rest; events per step."""
    sim.reset(torch.as_tensor(levels[0]), times[0])
    out = [sim.step(torch.as_tensor(levels[k]), times[k]) for k in range(1, len(times))]
    pix = torch.cat([o[0] for o in out]).cpu().numpy()
    t = torch.cat([o[1] for o in out]).cpu().numpy()
    p = torch.cat([o[2] for o in out]).cpu().numpy()
    return pix, t, p


def test_ramp_emits_one_event_per_threshold_at_interpolated_times(device, rng):
    C = 0.1 + 0.3 * torch.rand((), generator=rng).item()
    n_expected = int(torch.randint(1, 9, (), generator=rng))
    rise = C * (n_expected + 0.5)  # a known ramp, half a threshold past the last crossing
    L0 = float(torch.randn((), generator=rng))
    T = 0.01 + torch.rand((), generator=rng).item()
    for sign in (1.0, -1.0):
        sim = _sim(device, threshold_pos=C, threshold_neg=C)
        pix, t, p = _run(sim, np.array([[L0], [L0 + sign * rise]]), [0.0, T])
        assert len(t) == n_expected
        np.testing.assert_allclose(t, T * C * np.arange(1, n_expected + 1) / rise, rtol=1e-12)
        assert np.all(p == sign) and np.all(pix == 0)
        # the reference sits on the last crossed level
        assert sim.ref.item() == pytest.approx(L0 + sign * n_expected * C, abs=1e-12)


def test_ramp_split_into_many_renders_gives_the_same_events(device, rng):
    C, rise, T = 0.2, 1.3, 0.5  # 6 crossings
    steps = int(torch.randint(2, 40, (), generator=rng))
    times = np.linspace(0.0, T, steps + 1)
    pix, t, p = _run(_sim(device), (rise * times / T)[:, None], times)
    np.testing.assert_allclose(t, T * C * np.arange(1, 7) / rise, rtol=1e-9, atol=1e-12)
    assert np.all(p == 1)


def test_polarity_reversal_uses_the_reference_not_the_last_level(device):
    # up by 0.5 (2 events, reference 0.4), then down to 0.05: crossings of 0.2 and 0.0 -> 2 negative
    pix, t, p = _run(_sim(device), np.array([[0.0], [0.5], [-0.05]]), [0.0, 1.0, 2.0])
    assert list(p) == [1, 1, -1, -1]
    np.testing.assert_allclose(t, [0.4, 0.8, 1.0 + 0.3 / 0.55, 1.0 + 0.5 / 0.55], rtol=1e-12)


def test_no_events_below_threshold(device, rng):
    L = 0.19 * (2 * torch.rand(20, 4, generator=rng, dtype=torch.float64) - 1)  # within +-0.19 of 0
    L[0] = 0.0
    pix, t, p = _run(_sim(device, width=4), L.numpy(), np.arange(20) * 0.01)
    assert len(t) == 0


def test_refractory_period_drops_events_but_moves_the_reference(device):
    # 10 crossings 0.1 s apart; refractory 0.25 s keeps every third: t = 0.1, 0.4, 0.7, 1.0
    sim = _sim(device, refractory_s=0.25)
    pix, t, p = _run(sim, np.array([[0.0], [2.05]]), [0.0, 1.025])
    np.testing.assert_allclose(t, [0.1, 0.4, 0.7, 1.0], rtol=1e-9)
    assert sim.ref.item() == pytest.approx(2.0)
    # the refractory state carries into the next step: crossings at 1.1 and 1.2 are too close to 1.0
    pix, t2, p = _run_more(sim, [[2.65]], [1.325])
    np.testing.assert_allclose(t2, [1.3], rtol=1e-9)


def _run_more(sim, levels, times):
    out = [sim.step(torch.as_tensor(np.asarray(lv, dtype=np.float64)), tk) for lv, tk in zip(levels, times)]
    return (torch.cat([o[k] for o in out]).cpu().numpy() for k in range(3))


def _oracle(levels, times, c_pos, c_neg, refractory):
    """ESIM's per-pixel loop (fixed thresholds), written plainly: one crossing at a time."""
    events = []
    for i in range(levels.shape[1]):
        ref, last = levels[0, i], -math.inf
        for k in range(1, len(times)):
            a, b = levels[k - 1, i], levels[k, i]
            if b == a:
                continue
            pol = 1.0 if b > a else -1.0
            C = c_pos[i] if pol > 0 else c_neg[i]
            while True:
                level = ref + pol * C
                if not (pol > 0 and a < level <= b) and not (pol < 0 and b <= level < a):
                    break
                te = times[k - 1] + (level - a) / (b - a) * (times[k] - times[k - 1])
                if te - last >= refractory:
                    events.append((i, te, int(pol)))
                    last = te
                ref = level
    return events


@pytest.mark.parametrize("refractory", [0.0, 0.003])
def test_matches_sequential_oracle_on_random_signals(device, rng, refractory):
    P, T = 12, 30
    times = np.cumsum(0.001 + 0.004 * torch.rand(T, generator=rng, dtype=torch.float64).numpy())
    levels = torch.cumsum(0.3 * torch.randn(T, P, generator=rng, dtype=torch.float64), 0).numpy()
    seed = int(torch.randint(0, 2**31, (), generator=rng))
    sim = _sim(device, width=P, seed=seed, threshold_sigma=0.03, refractory_s=refractory)
    pix, t, p = _run(sim, levels, times)
    got = sorted(zip(pix.tolist(), t.tolist(), p.tolist()))
    want = sorted(_oracle(levels, times, sim.c_pos.cpu().numpy(), sim.c_neg.cpu().numpy(), refractory))
    assert len(got) == len(want) and len(want) > 20
    for g, w in zip(got, want):
        assert g[0] == w[0] and g[2] == w[2] and g[1] == pytest.approx(w[1], abs=1e-12)


def test_threshold_mismatch_is_per_pixel_and_clamped(device):
    sim = _sim(device, width=100, height=50, threshold_sigma=0.5, threshold_min=0.01)
    c = sim.c_pos.cpu().numpy()
    assert c.min() == pytest.approx(0.01) and c.std() > 0.1 and len(np.unique(c)) > 100


def test_noise_events_rate(device):
    sim = _sim(device, width=50, height=40, noise_rate_hz=100.0)
    pix, t, p = sim.noise_events(1.0, 2.0, np.random.default_rng(0))
    assert abs(len(t) - 200000) < 5 * math.sqrt(200000)
    assert t.min() > 1.0 and t.max() <= 2.0 and pix.max() < 2000 and set(np.unique(p)) == {-1, 1}


def test_log_luminance(device):
    rgb = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.5, 0.0, 0.0]], device=device)
    L = log_luminance(rgb, 1e-3).cpu().numpy()
    np.testing.assert_allclose(L, np.log(1e-3 + np.array([0.0, 1.0, 0.5 * 0.2126])), rtol=1e-6)
