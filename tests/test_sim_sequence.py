"""A tiny generated sequence: reads back through read_sequence, blur = mean of sub-frames, events
consistent with the images, determinism per seed."""

import os

import h5py
import numpy as np
import pytest
import yaml

from motiongs.data.sequence import load_frame_depth, load_frame_image, load_sharp_image, read_sequence
from motiongs.sim.esim import log_luminance
from motiongs.sim.generate import build_world, frame_times, generate
from motiongs.sim.params import SimParams

DEVICE = os.environ.get("MOTIONGS_TEST_DEVICE", "cpu")


def tiny_params(seed=3, **camera) -> SimParams:
    p = SimParams(seed=seed, frames=3)
    p.scene.name = "kitchen"
    p.scene.texture_size = 32
    p.camera.width, p.camera.height = 32, 24
    p.camera.min_subframes = 32
    p.events.threshold_sigma = 0.0
    p.events.refractory_s = 0.0
    p.trajectory.speed = 0.8
    for k, v in camera.items():
        setattr(p.camera, k, v)
    return p


@pytest.fixture(scope="module")
def seq_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim") / "seq"
    generate(tiny_params(), root, device=DEVICE)
    return root


def test_reads_back(seq_root):
    p = tiny_params()
    seq = read_sequence(seq_root)
    t_start, t_mid, t_end = frame_times(p)
    assert len(seq) == 3 and seq.calib.width == 32 and seq.calib.height == 24
    for i, f in enumerate(seq.frames):
        assert (f.t_start, f.t, f.t_end) == pytest.approx((t_start[i], t_mid[i], t_end[i]), abs=1e-12)
        assert load_frame_image(seq, f).shape == (24, 32, 3)
        assert load_sharp_image(seq, f).shape == (24, 32, 3)
        depth = load_frame_depth(seq, f)
        assert depth.shape == (24, 32) and depth.min() > 0.1 and depth.max() < 12.0
    ev = seq.events
    meta = yaml.safe_load((seq_root / "meta.yaml").read_text())
    assert len(ev) == meta["event_count"] > 100
    assert np.all(np.diff(ev.t) >= 0) and ev.t[0] >= 0.0 and ev.t[-1] <= t_end[-1]
    assert ev.x.min() >= 0 and ev.x.max() < 32 and ev.y.min() >= 0 and ev.y.max() < 24
    assert set(np.unique(ev.p)) == {-1, 1}
    assert meta["seed"] == 3 and meta["params"]["scene"]["name"] == "kitchen"
    assert meta["contrast_threshold"] == pytest.approx(0.2) and meta["image_encoding"] == "linear"
    assert (seq_root / "preview.png").is_file()
    # ground truth: at least every frame's mid-exposure, equal to the generating path
    gt = seq.groundtruth
    assert all(np.min(np.abs(gt.t - t)) < 1e-9 for t in t_mid)
    path = build_world(p, DEVICE).path
    np.testing.assert_allclose(gt.c2w, path.c2w(gt.t), atol=1e-6)


def test_blurred_frame_is_the_mean_of_its_subframes(seq_root):
    p = tiny_params()
    w = build_world(p, DEVICE)
    seq = read_sequence(seq_root, load_events=False)
    subframes = yaml.safe_load((seq_root / "meta.yaml").read_text())["subframes_per_frame"]
    assert min(subframes) >= 32
    for i, f in enumerate(seq.frames):
        times = np.linspace(f.t_start, f.t_end, subframes[i])
        rgb, _ = w.renderer.render(w.path.c2w(times))
        want = np.clip(rgb.double().mean(0).cpu().numpy(), 0, 1)
        np.testing.assert_allclose(load_frame_image(seq, f), want, atol=2.0 / 65535)
        sharp, _ = w.renderer.render(w.path.c2w([f.t_mid]))
        np.testing.assert_allclose(load_sharp_image(seq, f), np.clip(sharp[0].cpu().numpy(), 0, 1), atol=2.0 / 65535)
        # blur is real: the blurred frame differs from the sharp one
        assert np.abs(load_frame_image(seq, f) - load_sharp_image(seq, f)).mean() > 1e-3


def test_events_integrate_to_the_log_intensity_change(seq_root):
    """Without refractory period and noise, the events of a pixel sum to its reference level change:
    sum(p) C = L(t1) - L(t0) up to less than C (the reference starts at L(t0) and always stays within
    one threshold of L), over the whole recording, exposures and gaps alike. t0 and t1 are the first
    and last renders (start of the first exposure, end of the last)."""
    p = tiny_params()
    w = build_world(p, DEVICE)
    seq = read_sequence(seq_root)
    t0, t1 = seq.frames[0].t_start, seq.frames[-1].t_end
    rgb, _ = w.renderer.render(w.path.c2w([t0, t1]))
    L = log_luminance(rgb, p.events.log_eps).cpu().numpy()
    net = np.zeros((24, 32))
    np.add.at(net, (seq.events.y, seq.events.x), seq.events.p.astype(np.float64))
    change = L[1] - L[0]
    assert np.abs(change).max() > 0.6  # the test has something to track
    assert np.abs(0.2 * net - change).max() < 0.2 + 1e-6


def test_deterministic_per_seed(seq_root, tmp_path):
    again = generate(tiny_params(), tmp_path / "again", device=DEVICE)
    files = sorted(q.relative_to(seq_root) for q in seq_root.rglob("*") if q.is_file())
    assert files == sorted(q.relative_to(again) for q in again.rglob("*") if q.is_file())
    for rel in files:
        assert (seq_root / rel).read_bytes() == (again / rel).read_bytes(), rel
    other = generate(tiny_params(seed=4), tmp_path / "other", device=DEVICE)
    first = "images/frame_00000000.png"
    assert (other / first).read_bytes() != (seq_root / first).read_bytes()


def test_exposure_as_long_as_the_frame_interval(tmp_path):
    # exposure_s = 1/fps is allowed: each exposure starts at the time the previous one ended
    p = tiny_params(fps=20.0, exposure_s=0.05)
    seq = read_sequence(generate(p, tmp_path / "full", device=DEVICE))
    t = seq.events.t
    assert len(t) > 0 and np.all(np.diff(t) >= 0)
    t0, _, t1 = frame_times(p)
    np.testing.assert_allclose(t0[1:], t1[:-1])


def test_sensor_noise_is_poisson_gaussian():
    from motiongs.sim.camera import sensor_noise

    cam = SimParams().camera
    cam.gain, cam.full_well_e, cam.read_noise_e = 8.0, 8000.0, 3.0
    img = np.full((200, 200, 3), 0.4, np.float32)
    noisy = sensor_noise(img, cam, np.random.default_rng(0))
    scale = cam.full_well_e / cam.gain  # electrons per unit intensity
    want_std = np.sqrt(0.4 * scale + cam.read_noise_e**2) / scale
    assert noisy.mean() == pytest.approx(0.4, abs=3e-4)
    assert noisy.std() == pytest.approx(want_std, rel=0.03)


def test_noise_events_keep_the_stream_sorted(tmp_path):
    p = tiny_params()
    p.events.noise_rate_hz = 50.0
    p.events.refractory_s = 1e-4
    root = generate(p, tmp_path / "noisy", device=DEVICE)
    clean = read_sequence(generate(tiny_params(), tmp_path / "clean", device=DEVICE)).events
    ev = read_sequence(root).events
    with h5py.File(root / "events.h5") as f:  # as written (the reader would sort a stray file)
        assert np.all(np.diff(f["events/t"][:]) >= 0)
    t_end = frame_times(p)[2][-1]
    expected = 50.0 * 32 * 24 * t_end  # noise events over the recording
    extra = len(ev) - len(clean)  # (the refractory period also drops a few signal events)
    assert 0.5 * expected < extra < 1.5 * expected
