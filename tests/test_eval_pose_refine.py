"""eval --refine-poses: the pose refinement moves a perturbed pose back to the one that rendered the target."""

import json

import numpy as np
import pytest
import torch
from test_render_common import random_scene

from motiongs import lie
from motiongs.eval.pose_refine import PoseRefineConfig, refine_pose
from motiongs.render import rasterization


def test_refinement_recovers_a_perturbed_pose(rng, device):
    w, h = 40, 30
    scene = random_scene(rng, 300, 1, w, h, device, dtype=torch.float32)
    scene["scales"] = scene["scales"] * 3.0  # overlapping footprints: a smooth, well-textured image
    scene["opacities"] = torch.full_like(scene["opacities"], 0.9)
    args = [scene[k] for k in ("means", "quats", "scales", "opacities", "colors")]
    K = scene["Ks"][:1]
    true_view = scene["viewmats"][0].double().cpu()

    def render_fn(viewmat):
        out, _, _ = rasterization(*args, viewmat.to(device=device, dtype=torch.float32)[None], K, w, h)
        return out[0, ..., :3]

    with torch.no_grad():
        target = render_fn(true_view)
    xi = torch.cat([0.02 * torch.randn(3, generator=rng, dtype=torch.float64),  # ~1 px at 3 units
                    0.01 * torch.randn(3, generator=rng, dtype=torch.float64)])
    start = lie.apply_delta(true_view, xi)
    refined = refine_pose(render_fn, start, target, PoseRefineConfig(iters=150, lr_rot=0.002, lr_trans=0.004))
    err = lambda v: float(lie.se3_log(v @ torch.linalg.inv(true_view)).norm())
    with torch.no_grad():
        l1 = lambda v: float((render_fn(v) - target).abs().mean())
        assert l1(refined) < 0.5 * l1(start)
    assert err(refined) < 0.5 * err(start), (err(start), err(refined))


def test_eval_command_adds_pose_refined_metrics(tmp_path, device, capsys):
    from motiongs.cli import main
    from motiongs.sim.demo import demo_sequence

    seq = demo_sequence(tmp_path / "seq", frames=11, size=(32, 24), device=str(device))  # eval frames 5, 10
    run = tmp_path / "run"
    assert main(["map", str(seq), "--out", str(run), "--config", "a0", "--device", str(device),
                 "--set", "tracking.iters=5", "--set", "mapping.init_iters=20", "--set", "mapping.iters=2",
                 "--set", "mapping.final_refine_iters=2", "--set", "system.progress=false",
                 # few keyframes, so that frames 5 and 10 stay evaluation frames
                 "--set", "keyframes.translation=0.2", "--set", "keyframes.overlap=0.5"]) == 0
    capsys.readouterr()
    # an LPIPS an earlier evaluation wrote (these 32x24 images are below LPIPS's size, so the run has none)
    earlier = json.loads((run / "metrics.json").read_text())
    lpips_of_the_run = 0.25
    (run / "metrics.json").write_text(json.dumps({**earlier, "lpips": lpips_of_the_run}))
    assert main(["eval", str(run), "--refine-poses", "3", "--no-lpips", "--json", "--device", str(device)]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["pose_refine_iters"] == 3 and 0.0 < m["psnr_pose_refined"] < 100.0 and 0.0 < m["ssim_pose_refined"] <= 1.0
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["psnr_pose_refined"] == m["psnr_pose_refined"]
    assert saved["lpips"] == lpips_of_the_run  # the re-score without LPIPS keeps the run's own
    # --fps alike: it adds its two keys and keeps the earlier LPIPS and the pose-refined scores
    assert main(["eval", str(run), "--fps", "--no-lpips", "--json", "--device", str(device)]) == 0
    timed = json.loads(capsys.readouterr().out)
    assert timed["render_fps"] > 0.0 and timed["render_fps_device"] == ("cpu" if device.type == "cpu"
                                                                       else torch.cuda.get_device_name(device))
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["render_fps"] == timed["render_fps"] and saved["lpips"] == lpips_of_the_run
    assert saved["psnr_pose_refined"] == m["psnr_pose_refined"]

    # tools/common_frames.py: the frames no run made a keyframe, the map at the estimated poses
    import shutil

    from conftest import load_tool

    tool = load_tool("common_frames")
    other = tmp_path / "other"
    shutil.copytree(run, other)
    keyframes = [int(k) for k in (run / "keyframes.txt").read_text().split()]
    (other / "keyframes.txt").write_text("".join(f"{k}\n" for k in sorted(set(keyframes) | {3})))
    r = tool.score([run, other], str(device))
    assert r["frames"] == [i for i in range(11) if i not in set(keyframes) | {3}]
    assert r["runs"][str(run)] == r["runs"][str(other)]  # the same map and poses
    # at full resolution the protocol's renders are the same images (16-bit PNGs): its PSNR agrees
    per_frame = {row["frame"]: row["psnr"] for row in m["per_frame"]}
    alone = tool.score([run], str(device))
    assert set(per_frame) & set(alone["frames"])  # frames 5 and 10 are eval frames and no keyframes
    for i in set(per_frame) & set(alone["frames"]):
        one = tool.pose_refined_metrics(run, tool.read_sequence(seq, load_events=False), [i], 1, device,
                                        tool.PoseRefineConfig(iters=0))
        assert one["psnr_pose_refined"] == pytest.approx(per_frame[i], abs=1e-4)
    # the blurred input against its sharp ground truth, PSNR from its definition
    from motiongs.data.images import load_image

    want = np.mean([10 * np.log10(1.0 / np.mean((load_image(seq / "images" / f"frame_{i:08d}.png").astype(np.float64)
                                                  - load_image(seq / "sharp" / f"frame_{i:08d}.png")) ** 2))
                    for i in r["frames"]])
    assert r["blurred"]["psnr"] == pytest.approx(want, rel=1e-6)
    # --refine-poses: each run's poses refined on the shared frames, as pose_refined_metrics refines them
    refined = tool.score([run, other], str(device), refine_poses=3)
    assert refined["runs"][str(run)]["psnr"] == r["runs"][str(run)]["psnr"]
    want = tool.pose_refined_metrics(run, tool.read_sequence(seq, load_events=False), r["frames"], 1, device,
                                     tool.PoseRefineConfig(iters=3))
    assert refined["runs"][str(run)]["psnr_refined"] == pytest.approx(want["psnr_pose_refined"], abs=1e-4)
    assert "psnr_refined" not in r["runs"][str(run)]
    assert tool.main([str(run), str(tmp_path / "nowhere")]) == 1  # a missing run: an error, no traceback
    assert "error:" in capsys.readouterr().err
