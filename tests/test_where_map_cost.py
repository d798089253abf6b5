"""tools/where_map_cost.py: the squared-error difference of two maps goes to the bins where it was put."""

import cv2
import numpy as np
import pytest
from conftest import load_tool

from motiongs.cli import main as motiongs_main
from motiongs.data.sequence import load_sharp_image, read_sequence
from motiongs.errors import DataError
from motiongs.eval.protocol import to_working_resolution


def _tool():
    return load_tool("where_map_cost")


def _scene(rng, h=48, w=64) -> np.ndarray:  # [H, W, 3]: a smooth ramp with sharp-edged squares
    yy, xx = np.mgrid[:h, :w] / max(h, w)
    gt = np.stack([0.3 + 0.2 * xx, 0.3 + 0.2 * yy, 0.4 + 0.1 * xx * yy], axis=-1)
    for _ in range(6):
        y, x = rng.integers(4, h - 12), rng.integers(4, w - 12)
        gt[y:y + 8, x:x + 8] = rng.uniform(0.05, 0.95, 3)
    return gt


def _frames(gts, change) -> dict:
    return {i: (np.clip(change(gt), 0, 1), gt) for i, gt in enumerate(gts)}


def test_blurred_edges_and_a_colour_offset_land_where_they_were_put():
    tool, rng = _tool(), np.random.default_rng()
    gts = [_scene(rng) for _ in range(2)]
    noise = lambda gt: gt + rng.normal(0.0, 1e-3, gt.shape)
    a = _frames(gts, noise)
    blurred = tool.where_map_cost(a, _frames(gts, lambda gt: cv2.GaussianBlur(gt, (0, 0), 1.5)))
    edges = blurred["splits"]["edge"]
    assert edges[-1]["share"] > 0.6 and edges[0]["share"] < 0.15  # on the edges (uniform: 0.25 each)
    assert blurred["detail_gain"]["b"] < 0.8 and abs(blurred["detail_gain"]["a"] - 1.0) < 0.05
    assert blurred["frequency"]["low_share"] < 0.5 and blurred["psnr_b"] < blurred["psnr_a"]
    offset = tool.where_map_cost(a, _frames(gts, lambda gt: gt + 0.05))
    assert offset["frequency"]["low_share"] > 0.95
    assert np.allclose(offset["offset"]["b"], 0.05, atol=0.01)
    assert all(0.1 < row["share"] < 0.4 for row in offset["splits"]["edge"])  # everywhere alike
    assert abs(offset["detail_gain"]["b"] - 1.0) < 0.05
    # the band of the border
    def frame_edge(gt):
        out = gt.copy()
        out[:4] += 0.1
        return out
    band = tool.where_map_cost(a, _frames(gts, frame_edge), border=8)["splits"]["border"]
    assert band[1]["share"] > 0.99 and band[0]["share"] < 0.01


def test_events_split_follows_the_pixels_that_fired(tmp_path, device):
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "3", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16", "--set", "trajectory.speed=1.0"]) == 0
    tool, seq = _tool(), read_sequence(seq_dir)
    gt = to_working_resolution(load_sharp_image(seq, seq.frames[1]), 2).astype(np.float64)
    counts = tool.event_counts(seq, 1, gt.shape[:2])
    assert counts.shape == gt.shape[:2] and counts.sum() > 0 and (counts == 0).any()
    a = {1: (gt.copy(), gt)}
    b = {1: (np.clip(gt + 0.2 * (counts > 0)[..., None], 0, 1), gt)}  # wrong only where events fired
    rows = tool.where_map_cost(a, b, seq=seq)["splits"]["events"]
    assert rows[0]["bin"] == "0" and rows[0]["share"] == pytest.approx(0.0, abs=1e-12)
    assert sum(row["share"] for row in rows[1:]) == pytest.approx(1.0)
    # the sensor's finer detail: an error put where it is above its median lands in the top two quartiles
    detail = tool.sensor_detail(seq, 1, gt.shape[:2])
    assert detail.shape == gt.shape[:2] and (detail >= 0).all() and detail.max() > 0
    fine = detail > np.median(detail)
    rows = tool.where_map_cost(a, {1: (np.clip(gt + 0.2 * fine[..., None], 0, 1), gt)}, seq=seq)["splits"]
    assert sum(row["share"] for row in rows["sensor_detail"][2:]) == pytest.approx(1.0)
    with pytest.raises(DataError, match="has no frame 7"):  # maps of another sequence
        tool.where_map_cost({7: a[1]}, {7: b[1]}, seq=seq)
    panels = tool.write_panels(a, b, tmp_path / "png")
    assert [p.name for p in panels] == ["where_0001.png"]
    assert cv2.imread(str(panels[0])).shape == (gt.shape[0], 4 * gt.shape[1], 3)


def test_bad_input_is_named(tmp_path, capsys):
    tool = _tool()
    assert tool.main([str(tmp_path / "missing"), str(tmp_path)]) == 2
    assert "missing" in capsys.readouterr().err
    (tmp_path / "b").mkdir()
    np.savez(tmp_path / "b" / "frame_0001.npz", render=np.zeros((4, 4, 3)))  # no gt
    assert tool.main([str(tmp_path / "b"), str(tmp_path / "b")]) == 2
    assert "frame_0001.npz" in capsys.readouterr().err
    (tmp_path / "c").mkdir()
    np.savez(tmp_path / "c" / "frame_0002.npz", render=np.zeros((4, 4, 3)), gt=np.zeros((4, 4, 3)))
    (tmp_path / "d").mkdir()
    np.savez(tmp_path / "d" / "frame_0003.npz", render=np.zeros((4, 4, 3)), gt=np.zeros((4, 4, 3)))
    assert tool.main([str(tmp_path / "c"), str(tmp_path / "d")]) == 2
    assert "share no frame" in capsys.readouterr().err
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "frame_0004.npz").write_text("not an archive")
    assert tool.main([str(tmp_path / "e"), str(tmp_path / "c")]) == 2
    assert "frame_0004.npz" in capsys.readouterr().err
