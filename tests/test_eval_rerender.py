"""`motiongs eval RUN --rerender` (motiongs/eval/rerender.py): the eval frames rendered again from the
run's map and trajectory score what the run's own renders scored when nothing changed."""

import json

from motiongs.cli import main


def test_rerender_reproduces_a_downscaled_run_s_own_renders(tmp_path, device, capsys):
    from motiongs.sim.demo import demo_sequence

    seq = demo_sequence(tmp_path / "seq", frames=9, size=(40, 30), device=str(device))
    run = tmp_path / "run"
    assert main(["map", str(seq), "--out", str(run), "--config", "a0", "--device", str(device),
                 "--set", "tracking.iters=5", "--set", "mapping.init_iters=20", "--set", "mapping.iters=2",
                 "--set", "mapping.final_refine_iters=2", "--set", "system.progress=false",
                 "--set", "system.downscale=2", "--set", "keyframes.translation=0.2",
                 "--set", "keyframes.overlap=0.5"]) == 0
    before = json.loads((run / "metrics.json").read_text())
    renders = sorted((run / "renders").iterdir())
    assert renders and before["eval_frames"]
    for r in renders:  # gone: --rerender writes them again
        r.unlink()
    capsys.readouterr()
    assert main(["eval", str(run), "--rerender", "--no-lpips", "--json", "--device", str(device)]) == 0
    out = capsys.readouterr()
    after = json.loads(out.out)
    assert sorted((run / "renders").iterdir()) == renders
    assert f"re-rendered {len(before['eval_frames'])} eval frames" in out.err
    # the same poses up to trajectory.txt's printed digits (the run rendered from its records)
    assert abs(after["psnr"] - before["psnr"]) < 1e-4 and abs(after["psnr_working"] - before["psnr_working"]) < 1e-4
    (run / "map.ply").unlink()
    assert main(["eval", str(run), "--rerender", "--no-lpips", "--device", str(device)]) == 2
    assert "map.ply" in capsys.readouterr().err
