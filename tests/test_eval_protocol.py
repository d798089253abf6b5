"""The evaluation protocol on a tiny sequence and run folder, and `motiongs eval` end to end."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from motiongs.cli import main
from motiongs.data.images import load_image, save_image
from motiongs.data.sequence import SequenceWriter
from motiongs.data.tum import Trajectory, quat_wxyz_to_matrix, write_tum
from motiongs.data.types import Calibration
from motiongs.errors import DataError
from motiongs.eval import lpips as L
from motiongs.eval.ate import ate
from motiongs.eval.image_metrics import psnr_per_image, ssim_per_image
from motiongs.eval.protocol import blurred_input_baseline, eval_frame_indices, evaluate_run, measure_fps
from motiongs.eval.rpe import rpe

N, W, H = 12, 40, 32  # 40 x 32 is the smallest size LPIPS-Alex takes comfortably
KEYFRAMES = [0, 3, 7, 10]


def _np(rng):
    return np.random.default_rng(int(torch.randint(0, 2**31 - 1, (1,), generator=rng)))


def test_eval_frame_indices_are_every_fifth_frame_minus_keyframes():
    assert eval_frame_indices(23, [0, 4, 10, 11]) == [5, 15, 20]
    assert eval_frame_indices(5, []) == [0]
    assert eval_frame_indices(0, []) == []


@pytest.fixture
def tiny(tmp_path, rng):
    """A sequence with ground truth and sharp images, and a run whose poses are a similarity of it."""
    g = _np(rng)
    t = 0.1 + 0.05 * np.arange(N)
    c2w = np.tile(np.eye(4), (N, 1, 1))
    # 20 cm steps: with 5 cm ones the 4 mm noise below biased Umeyama's scale past 5 % in ~7 % of draws
    c2w[:, :3, 3] = np.cumsum(g.normal(scale=0.2, size=(N, 3)), 0)
    c2w[:, :3, :3] = quat_wxyz_to_matrix(g.normal(size=(N, 4)))
    gt = Trajectory(t=t, c2w=c2w)
    seq = tmp_path / "seq"
    sharp = [g.uniform(0.05, 0.95, size=(H, W, 3)).astype(np.float32) for _ in range(N)]
    with SequenceWriter(seq, Calibration(30.0, 30.0, W / 2, H / 2, W, H), {"exposure_s": 0.01}) as wr:
        for i in range(N):
            blurred = 0.5 * (sharp[i] + np.roll(sharp[i], 1, axis=1))  # a one-pixel horizontal smear
            wr.add_frame(t[i], t[i] - 0.005, t[i] + 0.005, blurred, sharp=sharp[i])
        wr.set_groundtruth(gt)

    run = tmp_path / "run"
    est = Trajectory(t=t.copy(), c2w=c2w.copy())
    est.c2w[:, :3, 3] = 0.5 * c2w[:, :3, 3] + 1.0 + g.normal(scale=0.004, size=(N, 3))  # scale 0.5, shift, noise
    write_tum(run / "trajectory.txt", est)
    (run / "keyframes.txt").write_text("".join(f"{k}\n" for k in KEYFRAMES))
    for i in eval_frame_indices(N, KEYFRAMES):
        noisy = np.clip(sharp[i] + g.normal(scale=0.03 * (1 + i), size=sharp[i].shape), 0, 1)
        save_image(run / "renders" / f"frame_{i:06d}.png", noisy)
    yaml.safe_dump({"system": {"sequence": str(seq)}}, (run / "config.yaml").open("w"))
    return seq, run


def test_evaluate_run_scores_the_protocol(tiny):
    seq, run = tiny
    (run / "metrics.json").write_text(json.dumps({"tracking_fps": 3.5}))  # the run's own key is kept
    m = evaluate_run(run, seq)
    assert m["eval_frames"] == [5] and m["n_eval_frames"] == 1  # frames 0 and 10 are keyframes
    from motiongs.data.tum import read_tum

    est, gt = read_tum(run / "trajectory.txt"), read_tum(seq / "groundtruth.txt")
    all_frames = ate(est, gt)
    assert m["ate_all_frames"]["rmse_cm"] == pytest.approx(all_frames.rmse_cm, rel=1e-9)
    assert m["ate_all_frames"]["scale"] == pytest.approx(2.0, rel=0.05)  # undoes the 0.5
    kf = ate(Trajectory(t=est.t[KEYFRAMES], c2w=est.c2w[KEYFRAMES]), gt)
    assert m["ate_rmse_cm"] == m["ate_keyframes"]["rmse_cm"] == pytest.approx(kf.rmse_cm, rel=1e-9)
    assert m["ate_keyframes"]["n_pairs"] == len(KEYFRAMES)
    assert m["ate_rmse_cm"] < 2.0  # noise of 4 mm per axis, scaled by 2
    want = rpe(est, gt, delta=1, scale=m["ate_all_frames"]["scale"])
    assert m["rpe"]["trans_rmse_cm"] == pytest.approx(want.trans_rmse_cm, rel=1e-9)
    assert m["rpe"]["n_pairs"] == N - 1 and m["rpe"]["rot_rmse_deg"] < 1e-6  # rotations are exact

    r = torch.from_numpy(load_image(run / "renders" / "frame_000005.png")).double()
    s = torch.from_numpy(load_image(seq / "sharp" / "frame_00000005.png")).double()
    assert m["psnr"] == pytest.approx(float(psnr_per_image(r, s)[0]), rel=1e-9)
    assert m["ssim"] == pytest.approx(float(ssim_per_image(r, s)[0]), rel=1e-9)
    if L.available():
        assert m["lpips"] == pytest.approx(L.lpips(r, s), rel=1e-9) and m["lpips"] > 0

    saved = json.loads((run / "metrics.json").read_text())
    assert saved["tracking_fps"] == 3.5 and saved["ate_rmse_cm"] == m["ate_rmse_cm"]
    assert saved["per_frame"][0]["frame"] == 5


def test_an_evaluation_without_lpips_keeps_the_earlier_lpips_of_the_same_frames(tiny):
    seq, run = tiny
    earlier = {"eval_frames": [5], "lpips": 0.25, "per_frame": [{"frame": 5, "psnr": 1.0, "lpips": 0.25}]}
    (run / "metrics.json").write_text(json.dumps(earlier))
    m = evaluate_run(run, seq, use_lpips=False)
    assert m["lpips"] is None  # not computed this time
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["lpips"] == 0.25 and saved["per_frame"][0]["lpips"] == 0.25
    assert saved["psnr"] == m["psnr"] and saved["per_frame"][0]["psnr"] == m["per_frame"][0]["psnr"] != 1.0
    (run / "metrics.json").write_text(json.dumps({**earlier, "eval_frames": [4]}))  # scored on other frames
    evaluate_run(run, seq, use_lpips=False)
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["lpips"] is None and "lpips" not in saved["per_frame"][0]


def test_blurred_input_baseline_scores_the_input_frames(tiny):
    seq, _ = tiny
    m = blurred_input_baseline(seq, KEYFRAMES, use_lpips=L.available())
    assert m["eval_frames"] == [5] and m["n_eval_frames"] == 1
    b = torch.from_numpy(load_image(seq / "images" / "frame_00000005.png")).double()
    s = torch.from_numpy(load_image(seq / "sharp" / "frame_00000005.png")).double()
    assert m["psnr"] == pytest.approx(float(psnr_per_image(b, s)[0]), rel=1e-9)
    assert m["ssim"] == pytest.approx(float(ssim_per_image(b, s)[0]), rel=1e-9) and m["ssim"] < 0.99
    assert blurred_input_baseline(seq, use_lpips=False)["eval_frames"] == [0, 5, 10]
    assert "psnr_working" not in m  # full resolution unless asked


def test_blurred_input_baseline_at_the_working_resolution(tiny):
    """downscale s: input and ground truth both area-averaged to 1/s, as runs mapped at 1/s are scored."""
    seq, _ = tiny
    m = blurred_input_baseline(seq, KEYFRAMES, use_lpips=False, downscale=2)
    b, s = (load_image(seq / d / "frame_00000005.png").astype(np.float64) for d in ("images", "sharp"))
    small = [torch.from_numpy(cv2.resize(x, (W // 2, H // 2), interpolation=cv2.INTER_AREA)) for x in (b, s)]
    assert m["working_downscale"] == 2
    assert m["psnr_working"] == pytest.approx(float(psnr_per_image(*small)[0]), rel=1e-9)
    # a one-pixel smear mostly averages out at half the resolution
    assert m["psnr_working"] > m["psnr"]


def test_a_run_with_another_eval_stride_is_scored_on_its_frames(tiny, rng):
    """system.eval_every in RUN/config.yaml: frames 0, k, 2k, ... less the keyframes, and the baseline alike."""
    seq, run = tiny
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    yaml.safe_dump({**cfg, "system": {**cfg["system"], "eval_every": 2}}, (run / "config.yaml").open("w"))
    frames = [2, 4, 6, 8]  # 0 and 10 are keyframes
    g = _np(rng)
    errors = {}
    for i in frames:
        s = load_image(seq / "sharp" / f"frame_{i:08d}.png")
        save_image(run / "renders" / f"frame_{i:06d}.png", np.clip(s + g.normal(scale=0.05, size=s.shape), 0, 1))
        r = torch.from_numpy(load_image(run / "renders" / f"frame_{i:06d}.png")).double()
        errors[i] = float(psnr_per_image(r, torch.from_numpy(s).double())[0])
    m = evaluate_run(run, seq, use_lpips=False, write=False)
    assert m["eval_every"] == 2 and m["eval_frames"] == frames and m["n_eval_frames"] == 4
    assert m["psnr"] == pytest.approx(np.mean([errors[i] for i in frames]), rel=1e-9)
    assert blurred_input_baseline(seq, KEYFRAMES, use_lpips=False, every=2)["eval_frames"] == frames
    yaml.safe_dump({**cfg, "system": {**cfg["system"], "eval_every": 0}}, (run / "config.yaml").open("w"))
    with pytest.raises(DataError, match="config.yaml.*eval_every"):
        evaluate_run(run, seq, use_lpips=False, write=False)


def test_interpolated_association_equals_nearest_on_a_shared_clock(tiny):
    seq, run = tiny
    near = evaluate_run(run, seq, use_lpips=False, write=False)
    interp = evaluate_run(run, seq, association="interpolate", use_lpips=False, write=False)
    assert interp["ate_all_frames"]["association"] == "interpolate"
    assert interp["ate_rmse_cm"] == pytest.approx(near["ate_rmse_cm"], rel=1e-9)
    assert not (run / "metrics.json").exists()  # write=False


def test_missing_lpips_weights_skip_lpips_with_a_note(tiny, monkeypatch, tmp_path):
    seq, run = tiny
    monkeypatch.setattr(L, "WEIGHTS", tmp_path / "absent.npz")
    m = evaluate_run(run, seq)
    assert m["lpips"] is None and m["psnr"] is not None
    assert any("LPIPS skipped" in msg and "convert_lpips" in msg for msg in m["messages"])


def test_partial_runs_and_missing_pieces(tiny):
    seq, run = tiny
    # a run that stopped after 8 frames: eval frames only among them, ATE over the tracked ones
    from motiongs.data.tum import read_tum

    est = read_tum(run / "trajectory.txt")
    write_tum(run / "trajectory.txt", Trajectory(t=est.t[:8], c2w=est.c2w[:8]))
    (run / "keyframes.txt").write_text("0\n3\n7\n")
    m = evaluate_run(run, seq, use_lpips=False)
    assert m["n_tracked_frames"] == 8 and m["eval_frames"] == [5] and m["ate_all_frames"]["n_pairs"] == 8
    assert m["lpips"] is None
    # no renders folder: image metrics are skipped with a note, ATE still computed
    for p in (run / "renders").iterdir():
        p.unlink()
    (run / "renders").rmdir()
    m = evaluate_run(run, seq, use_lpips=False)
    assert m["psnr"] is None and any("renders" in msg for msg in m["messages"])
    assert m["ate_rmse_cm"] is not None
    # fast motion: every 5th frame a keyframe, so no eval frame; the note says so, not "no renders"
    (run / "keyframes.txt").write_text("0\n3\n5\n7\n")
    m = evaluate_run(run, seq, use_lpips=False)
    assert m["eval_frames"] == [] and m["psnr"] is None and m["ate_rmse_cm"] is not None
    assert any("no eval frame" in msg for msg in m["messages"]), m["messages"]
    (run / "keyframes.txt").write_text("0\n3\n7\n")
    # a renders folder without the frame's render: an error naming the file
    (run / "renders").mkdir()
    with pytest.raises(DataError, match="frame_000005.png"):
        evaluate_run(run, seq)


def test_bad_run_folders_name_the_file(tiny, tmp_path):
    seq, run = tiny
    (run / "keyframes.txt").write_text("0\nthree\n")
    with pytest.raises(DataError, match="keyframes.txt.*line 2"):
        evaluate_run(run, seq)
    (run / "keyframes.txt").write_text("0\n99\n")
    with pytest.raises(DataError, match="keyframes.txt.*99"):
        evaluate_run(run, seq)
    (run / "keyframes.txt").unlink()
    with pytest.raises(DataError, match="keyframes.txt"):
        evaluate_run(run, seq)
    (run / "trajectory.txt").unlink()
    with pytest.raises(DataError, match="trajectory.txt"):
        evaluate_run(run, seq)
    with pytest.raises(DataError, match="sequence folder not found"):
        evaluate_run(run, tmp_path / "nowhere")


def test_render_of_wrong_size_is_refused(tiny):
    seq, run = tiny
    save_image(run / "renders" / "frame_000005.png", np.zeros((H, W + 2, 3), np.float32))
    with pytest.raises(DataError, match="frame_000005.png: image is 42x32"):
        evaluate_run(run, seq)


def test_cli_eval_uses_the_recorded_sequence_and_prints(tiny, capsys):
    seq, run = tiny
    assert main(["eval", str(run), "--json", "--no-lpips"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sequence"] == str(seq) and out["ate_rmse_cm"] is not None
    assert main(["eval", str(run), "--gt", str(seq), "--no-lpips"]) == 0
    text = capsys.readouterr().out
    assert "ATE RMSE" in text and "PSNR" in text and "RPE RMSE" in text
    assert (run / "metrics.json").is_file()


def test_cli_eval_errors_are_one_line(tiny, capsys, tmp_path):
    seq, run = tiny
    (run / "config.yaml").unlink()
    assert main(["eval", str(run)]) == 2
    assert "pass --gt" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "no_run"), "--gt", str(seq)]) == 2
    err = capsys.readouterr().err
    assert "no_run" in err and "not found" in err and "Traceback" not in err


def test_measure_fps_counts_calls(device):
    calls = []
    fps = measure_fps(lambda: calls.append(torch.ones(4, device=device).sum()), warmup=2, iters=7, device=device)
    assert len(calls) == 9 and fps > 0
    with pytest.raises(ValueError):
        measure_fps(lambda: None, iters=0)


def test_measure_fps_is_bounded_by_the_work(device):
    import time

    fps = measure_fps(lambda: time.sleep(0.004), warmup=0, iters=5, device=device)
    assert 10 < fps <= 250  # 4 ms a call can never give more than 250 calls a second


def test_final_map_fps_renders_the_saved_map(tiny, rng, device):
    from motiongs.data.sequence import read_sequence
    from motiongs.eval.protocol import final_map_fps
    from motiongs.gaussians import GaussianMap

    seq, run = tiny
    pts = torch.randn((20, 3), generator=rng) * 0.3 + torch.tensor([0.0, 0.0, 3.0])
    GaussianMap.from_points(pts, torch.rand((20, 3), generator=rng), torch.full((20,), 0.1), 0.5).save_ply(
        run / "map.ply")
    fps = final_map_fps(run, read_sequence(seq, load_events=False), device, warmup=1, iters=3)
    assert np.isfinite(fps) and fps > 0
    GaussianMap.empty("cpu").save_ply(run / "map.ply")
    with pytest.raises(DataError, match="no Gaussians"):
        final_map_fps(run, read_sequence(seq, load_events=False), device, warmup=0, iters=1)


def _map_in_view(run, rng, frame: int, n: int = 30, scale: float = 0.01) -> None:
    """RUN/map.ply: n small Gaussians 2-4 units before the run's camera at ``frame`` (sub-pixel at f = 30)."""
    from motiongs.data.tum import read_tum
    from motiongs.gaussians import GaussianMap

    c2w = torch.from_numpy(read_tum(run / "trajectory.txt").c2w[frame]).float()
    cam = torch.cat([torch.rand((n, 2), generator=rng) * 1.6 - 0.8, 2.0 + 2.0 * torch.rand((n, 1), generator=rng)], 1)
    pts = cam @ c2w[:3, :3].T + c2w[:3, 3]
    GaussianMap.from_points(pts, torch.rand((n, 3), generator=rng), torch.full((n,), scale), 0.8).save_ply(
        run / "map.ply")


def test_final_map_fps_times_the_scored_renders_low_pass(tiny, rng, device, monkeypatch):
    import motiongs.render as render_mod
    from motiongs.data.sequence import read_sequence
    from motiongs.eval.protocol import final_map_fps

    seq, run = tiny
    _map_in_view(run, rng, 5)
    # a half-resolution run with its own low-pass: its full-size renders use 2^2 x 0.5 px^2 (render.scale_eps2d)
    yaml.safe_dump({"system": {"sequence": str(seq), "downscale": 2}, "render": {"eps2d": 0.5}},
                   (run / "config.yaml").open("w"))
    seen, real = [], render_mod.rasterization
    monkeypatch.setattr(render_mod, "rasterization", lambda *a, **kw: (seen.append(kw), real(*a, **kw))[1])
    assert final_map_fps(run, read_sequence(seq, load_events=False), device, warmup=1, iters=2) > 0
    assert len(seen) == 3 and all(kw["eps2d"] == pytest.approx(2.0) for kw in seen)


def test_pose_refined_scores_keep_the_runs_low_pass(tiny, rng, device):
    from motiongs.data.sequence import load_sharp_image, read_sequence
    from motiongs.data.tum import read_tum
    from motiongs.eval.pose_refine import MapRenderer, PoseRefineConfig, pose_refined_metrics, psnr_of, viewmat_at
    from motiongs.gaussians import GaussianMap

    seq, run = tiny
    _map_in_view(run, rng, 5)
    yaml.safe_dump({"system": {"sequence": str(seq)}, "render": {"eps2d": 3.0}}, (run / "config.yaml").open("w"))
    sequence = read_sequence(seq, load_events=False)
    got = pose_refined_metrics(run, sequence, [5], 1, device, PoseRefineConfig(iters=0))["psnr_pose_refined"]
    gmap = GaussianMap.load_ply(run / "map.ply", device=device)
    view = viewmat_at(read_tum(run / "trajectory.txt"), 5)
    gt = torch.from_numpy(load_sharp_image(sequence, sequence.frames[5])).float()
    psnr = {e: psnr_of(MapRenderer(gmap, sequence.calib, 1, eps2d=e)(view)[0], gt) for e in (3.0, 0.3)}
    assert got == pytest.approx(psnr[3.0], abs=1e-6)
    assert abs(psnr[3.0] - psnr[0.3]) > 0.05  # the low-pass matters for these sub-pixel Gaussians


def test_small_images_skip_lpips_with_a_message(rng):
    from motiongs.eval.protocol import score_images

    img = torch.rand(20, 24, 3, generator=rng, dtype=torch.float64).numpy()
    messages: list[str] = []
    out = score_images([(0, Path("frame.png"), img, img)], torch.device("cpu"), True, messages)
    assert out["lpips"] is None and out["psnr"] > 100 and out["ssim"] == pytest.approx(1.0)
    assert any("LPIPS skipped" in m and "31" in m for m in messages)


def test_working_resolution_metrics_for_downscaled_runs(tiny):
    seq, run = tiny
    m = evaluate_run(run, seq, use_lpips=False, write=False)
    assert "psnr_working" not in m  # mapped at full size: nothing more to say
    yaml.safe_dump({"system": {"sequence": str(seq), "downscale": 2}}, (run / "config.yaml").open("w"))
    m = evaluate_run(run, seq, use_lpips=False, write=False)
    r = np.clip(load_image(run / "renders" / "frame_000005.png"), 0, 1).astype(np.float64)
    s = load_image(seq / "sharp" / "frame_00000005.png").astype(np.float64)
    area = lambda a: cv2.resize(a, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
    r2, s2 = torch.from_numpy(area(r)), torch.from_numpy(area(s))
    assert m["working_downscale"] == 2
    assert m["psnr_working"] == pytest.approx(float(psnr_per_image(r2, s2)[0]), rel=1e-9)
    assert m["ssim_working"] == pytest.approx(float(ssim_per_image(r2, s2)[0]), rel=1e-9)
    back = torch.from_numpy(cv2.resize(area(s), (W, H), interpolation=cv2.INTER_LINEAR))
    assert m["psnr_resolution_ceiling"] == pytest.approx(float(psnr_per_image(back, torch.from_numpy(s))[0]), rel=1e-9)
    # averaging away per-pixel noise: the render is closer to the truth at half size than at full size
    assert m["psnr_working"] > m["psnr"]
    yaml.safe_dump({"system": {"downscale": 0}}, (run / "config.yaml").open("w"))
    with pytest.raises(DataError, match="downscale"):
        evaluate_run(run, seq, use_lpips=False, write=False)
