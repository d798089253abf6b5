"""tools/gpu_batches.sh: several gpu_quick.sh batches in one lent-GPU call, packed into the few files
the machine returns. Run here with no time budget (no SLAM run starts), so only the plumbing is tested:
each batch gets its own rows and overrides, and everything comes back in batches.tgz plus one report
per batch."""

import os
import subprocess
import sys
import tarfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(tmp_path: Path, batches: str | None, **extra: str) -> subprocess.CompletedProcess:
    # gpu_quick.sh calls `python3`: make it this interpreter, whichever environment the tests run in
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    if not (bin_dir / "python3").exists():  # a test may have put its own shim there
        (bin_dir / "python3").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')  # a link would lose a venv
        (bin_dir / "python3").chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", OUT=str(tmp_path / "out"),
               SUITE=str(tmp_path / "suite"), RUNS_ROOT=str(tmp_path / "runs"), BUDGET_MIN="0", DEVICE="cpu", **extra)
    for key in ("BATCHES", "REFINE", "REFINE_POSES"):  # none from the caller's environment
        if key not in extra:
            env.pop(key, None)
    if batches is not None:
        env["BATCHES"] = batches
    (tmp_path / "out").mkdir(exist_ok=True)
    return subprocess.run(["bash", str(REPO / "tools" / "gpu_batches.sh")], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)


def test_batches_run_apart_and_come_back_packed(tmp_path):
    # suite names whose folders exist (nothing to simulate) but hold no frames
    for name in ("office_harsh", "living_shaky"):
        (tmp_path / "suite" / name).mkdir(parents=True)
        (tmp_path / "suite" / name / "meta.yaml").write_text("{}\n")
    result = _run(tmp_path, "one|office_harsh|A0|0|;two|office_harsh living_shaky|A0,A1-gap|0,1|mapping.iters=30")
    assert result.returncode == 0, result.stdout + result.stderr
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["batches.tgz", "one.md", "two.md"]
    with tarfile.open(out / "batches.tgz") as tar:
        members = {m.name.lstrip("./") for m in tar.getmembers()}
    for batch in ("one", "two"):
        assert {f"{batch}/results.md", f"{batch}/runs.tgz", f"{batch}/batch.log"} <= members
    one, two = (out / "one.md").read_text(), (out / "two.md").read_text()
    assert "mapping.iters=30" in two and "mapping.iters=30" not in one  # each batch its own overrides
    assert "## living_shaky" not in one and "A1, a keyframe" in two and "A1, a keyframe" not in one
    assert "living_shaky: skipped" in result.stdout and "--- two" in result.stdout
    # the 16 default slots shared by run counts (1 and 2 x 2 x 2 = 8), not evenly
    assert "batch one: 1 runs, 1 at once" in result.stdout and "batch two: 8 runs, 14 at once" in result.stdout
    assert (tmp_path / "runs" / "one").is_dir() and (tmp_path / "runs" / "two").is_dir()


def test_refine_poses_reaches_every_batch_s_suite_run(tmp_path):
    """REFINE_POSES=N asks run_suite.py for the pose-refined score of each run in the same call."""
    (tmp_path / "suite" / "office_harsh").mkdir(parents=True)
    (tmp_path / "suite" / "office_harsh" / "meta.yaml").write_text("{}\n")
    calls = tmp_path / "calls.txt"
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python3").write_text(f'#!/bin/sh\necho "$@" >> "{calls}"\nexec "{sys.executable}" "$@"\n')
    (bin_dir / "python3").chmod(0o755)
    suite_runs = lambda: [c for c in calls.read_text().splitlines() if "run_suite.py" in c]
    assert _run(tmp_path, "one|office_harsh|A0|0|;two|office_harsh|A0|0|", REFINE_POSES="50").returncode == 0
    assert len(suite_runs()) == 2 and all("--refine-poses 50" in c for c in suite_runs())
    calls.unlink()
    assert _run(tmp_path, "one|office_harsh|A0|0|").returncode == 0
    assert len(suite_runs()) == 1 and "--refine-poses" not in suite_runs()[0]


def test_no_batches_is_a_clear_error(tmp_path):
    result = _run(tmp_path, None)
    assert result.returncode != 0 and "BATCHES" in result.stderr and "REFINE" in result.stderr


def test_a_bare_machine_is_named_before_anything_runs(tmp_path):
    # a lent machine given back between calls comes back without Warp: say so, not 20 tracebacks
    bin_dir = tmp_path / "bare"
    bin_dir.mkdir()
    (bin_dir / "python3").write_text("#!/bin/sh\nexit 1\n")  # an interpreter that imports nothing
    (bin_dir / "python3").chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", OUT=str(tmp_path),
               BATCHES="one|office_harsh|A0|0|")
    result = subprocess.run(["bash", str(REPO / "tools" / "gpu_batches.sh")], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 3 and "gpu_session.sh" in result.stderr
    assert list(tmp_path.iterdir()) == [bin_dir]  # nothing simulated, nothing packed


def test_refine_scores_kept_maps_and_names_missing_ones(tmp_path, device):
    import json

    from motiongs.cli import main
    from motiongs.sim.demo import demo_sequence

    demo_sequence(tmp_path / "suite" / "tiny", frames=11, size=(32, 24), device=str(device))
    run = tmp_path / "runs" / "b" / "tiny" / "A0"
    assert main(["map", str(tmp_path / "suite" / "tiny"), "--out", str(run), "--config", "a0", "--device", "cpu",
                 "--set", "tracking.iters=5", "--set", "mapping.init_iters=20", "--set", "mapping.iters=2",
                 "--set", "mapping.final_refine_iters=2", "--set", "system.progress=false",
                 "--set", "keyframes.translation=0.2", "--set", "keyframes.overlap=0.5"]) == 0
    result = _run(tmp_path, None, REFINE="b/tiny/A0 b/tiny/A1", REFINE_STEPS="2")
    assert result.returncode != 0, result.stdout + result.stderr  # b/tiny/A1 has no map
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["refined.tgz"]  # no batches, no batches.tgz
    with tarfile.open(out / "refined.tgz") as tar:
        files = {Path(m.name).name: m for m in tar.getmembers() if m.isfile()}
        assert set(files) == {"b_tiny_A0.txt", "b_tiny_A0.metrics.json", "b_tiny_A1.txt"}
        text = {k: tar.extractfile(v).read().decode() for k, v in files.items()}
    assert "refined b/tiny/A0: rc 0" in text["b_tiny_A0.txt"]
    assert json.loads(text["b_tiny_A0.metrics.json"])["pose_refine_iters"] == 2
    assert "no map to refine" in text["b_tiny_A1.txt"] and "b/tiny/A1/map.ply" in text["b_tiny_A1.txt"]


def test_keep_maps_brings_the_named_runs_maps_back(tmp_path):
    """KEEP_MAPS: the named runs' map.ply join runs.tgz (for track_gap elsewhere); every other map and
    the renders stay out."""
    import io

    (tmp_path / "suite" / "office_harsh").mkdir(parents=True)
    (tmp_path / "suite" / "office_harsh" / "meta.yaml").write_text("{}\n")
    for row in ("A0", "A0.seed1"):  # finished-looking runs left in the batch's folder
        run = tmp_path / "runs" / "one" / "office_harsh" / row
        (run / "renders").mkdir(parents=True)
        (run / "map.ply").write_text(f"ply of {row}\n")
        (run / "renders" / "0000.png").write_text("png\n")
        (run / "trajectory.txt").write_text("0 0 0 0 0 0 0 1\n")
    assert _run(tmp_path, "one|office_harsh|A0|0|", KEEP_MAPS="A0 A9").returncode == 0
    with tarfile.open(tmp_path / "out" / "batches.tgz") as outer:
        inner = outer.extractfile(next(m for m in outer.getmembers() if m.name.endswith("one/runs.tgz")))
        with tarfile.open(fileobj=io.BytesIO(inner.read())) as tar:
            names = {m.name.lstrip("./") for m in tar.getmembers() if m.isfile()}
            kept = tar.extractfile(next(m for m in tar.getmembers() if m.name.endswith("A0/map.ply"))).read()
    assert "office_harsh/A0/map.ply" in names and kept == b"ply of A0\n"
    assert "office_harsh/A0.seed1/map.ply" not in names and "office_harsh/A0.seed1/trajectory.txt" in names
    assert not any("renders" in n for n in names) and not any(n.endswith(".small.tar") for n in names)
