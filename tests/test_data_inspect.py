"""`motiongs inspect SEQ`: the summary of a written sequence, without events, and bad input."""

import json

import numpy as np
import pytest

from motiongs.cli import main
from motiongs.data.sequence import SequenceWriter
from motiongs.data.tum import Trajectory
from motiongs.data.types import Calibration
from motiongs.events.stream import EventStream

W, H = 16, 12
TIMES = [0.1, 0.2, 0.3, 0.4, 0.5]
PER_FRAME = [4, 6, 8, 10, 0]  # events spread over each frame's exposure; the last frame has none


def _write(root, *, events=True, exposure=0.02, gt_times=TIMES[:4], dist=None):
    calib = Calibration(fx=20.0, fy=21.0, cx=7.5, cy=5.5, width=W, height=H,
                        dist=np.zeros(5) if dist is None else np.asarray(dist, dtype=np.float64))
    writer = SequenceWriter(root, calib, {"contrast_threshold": 0.2}, events_format="npz", bit_depth=8)
    img = np.full((H, W, 3), 0.5)
    for i, t in enumerate(TIMES):
        writer.add_frame(t, t - exposure / 2, t + exposure / 2, img, sharp=img,
                         depth=np.ones((H, W)) if i < 2 else None)
    if events:
        t = np.concatenate([ti + np.linspace(-0.01, 0.01, k) for ti, k in zip(TIMES, PER_FRAME)])
        n = len(t)
        p = np.where(np.arange(n) < 3 * n // 4, 1, -1)
        writer.set_events(EventStream.from_arrays(np.arange(n) % W, np.arange(n) % H, t, p, W, H))
    if gt_times is not None:
        writer.set_groundtruth(Trajectory(t=np.array(gt_times), c2w=np.tile(np.eye(4), (len(gt_times), 1, 1))))
    writer.close()
    return root


def _inspect(capsys, *args) -> dict:
    assert main(["inspect", *map(str, args), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_inspect_reports_a_sequence(tmp_path, capsys):
    seq = _write(tmp_path / "seq", dist=[0.01, 0, 0, 0, 0])
    r = _inspect(capsys, seq)
    assert r["folder"] == str(seq) and r["image_size"] == [W, H]
    assert r["intrinsics"]["fx"] == 20.0 and r["intrinsics"]["cy"] == 5.5 and r["intrinsics"]["distorted"]
    fr = r["frames"]
    assert fr["count"] == 5 and fr["t_first"] == 0.1 and fr["t_last"] == 0.5
    assert fr["span_s"] == pytest.approx(0.4) and fr["rate_hz"] == pytest.approx(10.0)
    assert fr["exposure_source"] == "exposures.txt"
    assert fr["exposure_s"]["median"] == pytest.approx(0.02)
    ev = r["events"]
    assert ev["file"] == str(seq / "events.npz") and ev["loaded"]
    assert ev["count"] == sum(PER_FRAME) == 28
    assert ev["t_first"] == pytest.approx(0.09) and ev["t_last"] == pytest.approx(0.41)
    assert ev["duration_s"] == pytest.approx(0.32) and ev["rate_per_s"] == pytest.approx(28 / 0.32)
    assert ev["on_fraction"] == pytest.approx(21 / 28)
    assert ev["per_frame_exposure_median"] == 6.0
    gt = r["groundtruth"]
    assert gt["present"] and gt["poses"] == 4 and gt["span_s"] == pytest.approx(0.3)
    assert not gt["covers_frames"] and gt["frames_outside_span"] == 1
    assert r["sharp_images"] == {"present": True, "frames": 5}
    assert r["depth"] == {"present": True, "frames": 2}
    assert r["contrast_threshold"] == 0.2
    text = "\n".join(r["warnings"])
    assert "1 frame has an exposure reaching outside the event time span" in text
    assert "does not cover 1 frame" in text and "depth maps for 2 of 5 frames" in text
    assert "zero exposure" not in text

    # --no-events: the file is named but not read
    r = _inspect(capsys, seq, "--no-events")
    assert r["events"] == {"file": str(seq / "events.npz"), "loaded": False}
    # the table prints too
    assert main(["inspect", str(seq)]) == 0
    out = capsys.readouterr().out
    assert "events per exposure" in out and "warning:" in out


def test_inspect_without_events(tmp_path, capsys):
    seq = _write(tmp_path / "seq", events=False, exposure=0.0, gt_times=None)
    r = _inspect(capsys, seq)
    assert r["frames"]["count"] == 5 and r["frames"]["exposure_s"] == {"min": 0.0, "median": 0.0, "max": 0.0}
    assert r["events"] == {"file": None, "loaded": False}
    assert r["groundtruth"] == {"present": False}
    assert not r["intrinsics"]["distorted"]
    text = "\n".join(r["warnings"])
    assert "5 frames have zero exposure" in text and "no events file" in text and "no groundtruth.txt" in text
    assert main(["inspect", str(seq)]) == 0
    assert "none" in capsys.readouterr().out


def test_inspect_bad_input(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["inspect", str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(missing) in err and "not found" in err

    seq = _write(tmp_path / "seq")
    (seq / "calib.txt").write_text("20 21 7.5\n")
    assert main(["inspect", str(seq), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.strip().splitlines()) == 1
    assert "calib.txt" in captured.err
