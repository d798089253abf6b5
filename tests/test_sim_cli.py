"""`motiongs simulate`: arguments, errors, the benchmark suite configs, the cached demo sequence."""

import pytest

from motiongs.cli import main
from motiongs.data.sequence import read_sequence
from motiongs.sim.demo import demo_sequence
from motiongs.sim.params import load_params, suite_sequences
from motiongs.sim.scenes import SCENES


def tiny(device) -> list[str]:
    return ["--frames", "2", "--size", "32x24", "--device", str(device), "--set", "scene.texture_size=16"]


def test_simulate_writes_a_sequence(tmp_path, capsys, device):
    out = tmp_path / "seq"
    TINY = tiny(device)
    assert main(["simulate", str(out), "--scene", "studio", "--seed", "5", "--exposure", "30", *TINY]) == 0
    seq = read_sequence(out)
    assert len(seq) == 2 and seq.meta["seed"] == 5 and seq.meta["params"]["scene"]["name"] == "studio"
    assert seq.frames[0].exposure == pytest.approx(0.03)
    assert (out / "preview.png").is_file()
    # a second run refuses to overwrite, unless asked
    assert main(["simulate", str(out), *TINY]) == 2
    assert "already there" in capsys.readouterr().err
    assert main(["simulate", str(out), "--overwrite", "--seed", "6", *TINY]) == 0
    assert read_sequence(out).meta["seed"] == 6


@pytest.mark.parametrize("bad, message", [
    (["--size", "32by24"], "--size"),
    (["--scene", "moon"], "unknown scene"),
    (["--set", "camera.nope=1"], "unknown key"),
    (["--set", "camera.exposure_s=1.0"], "exposure_s"),
    (["--frames", "0"], "frames"),
    (["--device", "gpu7"], "--device"),
])
def test_bad_arguments_give_one_clear_line(tmp_path, capsys, bad, message):
    assert main(["simulate", str(tmp_path / "x"), *bad]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_list_scenes(capsys):
    assert main(["simulate", "--list-scenes"]) == 0
    assert capsys.readouterr().out.split() == list(SCENES)


def test_suite_configs():
    names = [n for n, _ in suite_sequences("suite")]
    assert len(names) >= 5
    combos = set()
    for n in names:
        p = load_params(f"benchmark/{n}.yaml")
        assert 100 <= p.frames <= 300 and p.camera.width >= 320 and p.camera.height >= 240
        assert p.events.threshold_pos == p.events.threshold_neg == 0.2
        combos.add((p.scene.name, p.trajectory.speed, p.camera.exposure_s, p.camera.noise, p.camera.gain))
    assert len(combos) == len(names) and len({c[0] for c in combos}) >= 5
    easy, hard = load_params("benchmark/easy.yaml"), load_params("benchmark/hard.yaml")
    assert easy.trajectory.speed < hard.trajectory.speed and easy.camera.exposure_s < hard.camera.exposure_s
    assert hard.camera.noise and not easy.camera.noise


def test_severe_suite_is_the_suite_under_persistent_blur():
    regular = [load_params(c) for _, c in suite_sequences("suite")]
    severe = suite_sequences("suite_severe")
    assert [n for n, _ in severe] and all(n.endswith("_severe") for n, _ in severe)
    assert {p.scene.name for p in regular} == {load_params(c).scene.name for _, c in severe}
    hard = load_params("benchmark/hard.yaml")
    for _, cfg in severe:
        p = load_params(cfg)
        twin = next(r for r in regular if r.scene.name == p.scene.name)
        assert (p.seed, p.camera.noise, p.camera.gain) == (twin.seed, twin.camera.noise, twin.camera.gain)
        assert p.camera.exposure_s == pytest.approx(1.0 / p.camera.fps)  # the exposure fills the interval
        assert p.trajectory.speed > hard.trajectory.speed and p.trajectory.aggressive_segments == 0


def test_harsh_suite_is_the_severe_suite_under_a_harsher_motion():
    severe = {load_params(c).scene.name: load_params(c) for _, c in suite_sequences("suite_severe")}
    harsh = suite_sequences("suite_harsh")
    assert len(harsh) == len(severe) and all(n.endswith("_harsh") for n, _ in harsh)
    for _, cfg in harsh:
        p = load_params(cfg)
        twin = severe[p.scene.name]
        assert (p.seed, p.camera.noise, p.camera.gain, p.camera.exposure_s) == (
            twin.seed, twin.camera.noise, twin.camera.gain, twin.camera.exposure_s)
        t, s = p.trajectory, twin.trajectory
        assert t.speed > s.speed and t.yaw_step_deg > s.yaw_step_deg and t.shake_deg > s.shake_deg
        assert t.speed_change > s.speed_change == 0  # and the speed changes within the first frames


def test_suite_list_of_ones_own(tmp_path, capsys, device):
    (tmp_path / "mine.yaml").write_text("sequences: [tiny_one, bedroom_easy]\n")
    (tmp_path / "tiny_one.yaml").write_text("inherit_from: benchmark/easy.yaml\nscene: {name: studio}\nseed: 9\n")
    seqs = dict(suite_sequences(tmp_path / "mine.yaml"))
    assert seqs["tiny_one"] == tmp_path / "tiny_one.yaml" and seqs["bedroom_easy"].name == "bedroom_easy.yaml"
    out = tmp_path / "out"
    assert main(["simulate", str(out), "--suite", "--suite-list", str(tmp_path / "mine.yaml"), "--frames", "1",
                 "--size", "24x16", "--device", str(device), "--set", "scene.texture_size=8",
                 "--set", "camera.min_subframes=4"]) == 0
    assert read_sequence(out / "tiny_one").meta["seed"] == 9
    (tmp_path / "bad.yaml").write_text("sequences: [no_such_sequence]\n")
    for listed, message in [("nope", "no such file, nor a shipped suite"), (tmp_path / "bad.yaml", "no_such_sequence")]:
        assert main(["simulate", str(out), "--suite", "--suite-list", str(listed)]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


def test_suite_rejects_per_sequence_options(tmp_path, capsys):
    assert main(["simulate", str(tmp_path), "--suite", "--scene", "office"]) == 2
    assert "--suite" in capsys.readouterr().err


def test_demo_sequence_is_cached(tmp_path, monkeypatch, device):
    monkeypatch.setenv("MOTIONGS_CACHE", str(tmp_path / "cache"))
    root = demo_sequence(frames=3, size=(32, 24), device=str(device))
    assert root.parent == tmp_path / "cache" and len(read_sequence(root)) == 3
    stamp = (root / "meta.yaml").stat().st_mtime_ns
    assert demo_sequence(frames=3, size=(32, 24), device=str(device)) == root
    assert (root / "meta.yaml").stat().st_mtime_ns == stamp  # reused, not regenerated
    assert not list((tmp_path / "cache").glob("*.tmp-*"))


def test_demo_cache_key_follows_the_generators_source(tmp_path, monkeypatch):
    import sys

    from motiongs.sim import demo

    pkg = tmp_path / "src" / "fakegen"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "path.py").write_text("SPEED = 1.0\n")
    monkeypatch.syspath_prepend(str(tmp_path / "src"))
    monkeypatch.setattr(demo, "GENERATOR_MODULES", ("fakegen",))
    fingerprint = demo.generator_fingerprint.__wrapped__  # uncached
    before = fingerprint()
    (pkg / "path.py").write_text("SPEED = 2.0\n")  # a change of the generator's code: another key
    assert fingerprint() != before
    sys.modules.pop("fakegen", None)
    # and the folder name carries it: the same parameters under another fingerprint name another folder
    monkeypatch.setenv("MOTIONGS_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(demo, "generate", lambda params, out, **kw: (out.mkdir(parents=True),
                                                                     (out / "meta.yaml").write_text("{}")))
    monkeypatch.setattr(demo, "generator_fingerprint", lambda: "a")
    first = demo.demo_sequence(frames=3, size=(32, 24))
    monkeypatch.setattr(demo, "generator_fingerprint", lambda: "b")
    assert demo.demo_sequence(frames=3, size=(32, 24)) != first


def test_suite_writes_every_sequence(tmp_path, capsys, device):
    names = [n for n, _ in suite_sequences("suite")]
    assert main(["simulate", str(tmp_path), "--suite", "--frames", "1", "--size", "24x16", "--device", str(device),
                 "--set", "scene.texture_size=8", "--set", "camera.min_subframes=4"]) == 0
    for n in names:
        seq = read_sequence(tmp_path / n)
        assert len(seq) == 1 and seq.meta["name"] == n
        assert seq.meta["params"] == {**seq.meta["params"], "seed": load_params(f"benchmark/{n}.yaml").seed}
    # a second run keeps what is there
    again = ["simulate", str(tmp_path), "--suite", "--frames", "1", "--size", "24x16", "--device", str(device)]
    assert main(again) == 0
    assert "kept" in capsys.readouterr().out
