"""tools/event_loss_at_truth.py: L_LI of the simulator's true renders ranks the truth above no motion."""

import pytest
from conftest import load_tool

from motiongs.cli import main as motiongs_main
from motiongs.data.sequence import read_sequence
from motiongs.errors import DataError


def _tool():
    return load_tool("event_loss_at_truth")


def test_truth_beats_no_motion_and_bad_input_is_named(tmp_path, device, capsys):
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "3", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16", "--set", "trajectory.speed=1.0"]) == 0
    tool = _tool()
    seq = read_sequence(seq_dir)
    result = tool.losses_at_truth(seq, [1], downscale=2, subframes=5, device=str(device), log=lambda m: None,
                                  align="none")
    for window in ("interval", "cumulative"):
        rows = result[window]
        assert rows["truth"] < rows["no motion"], window
        assert rows["truth"] < rows["contrast x2.0"], window
        assert "shifted +0.5 exposure" in rows and rows["shifted +0.5 exposure"] != rows["truth"]
        # log changes are blind to a gain (up to log_eps) but not to an additive level
        assert abs(rows["gain x1.1"] / rows["truth"] - 1) < 1e-2, window
        assert abs(rows["offset -0.04"] / rows["truth"] - 1) > abs(rows["gain x1.1"] / rows["truth"] - 1), window
    # the event pairs read the renders interpolated between sub-frames: on this coarse, fast sequence
    # they need 17 (at 5 or 9 lower contrasts score better, and at half resolution no motion does:
    # docs/results.md section 5, ninth session); at full resolution and 17 the truth wins
    rows = tool.losses_at_truth(seq, [1], downscale=1, subframes=17, device=str(device), log=lambda m: None,
                                align="none")["events"]
    assert rows["truth"] < rows["no motion"] and rows["truth"] < rows["contrast x2.0"]
    for align in ("sample", "render"):  # the renders resampled at the kept event pixels, two ways
        aligned = tool.losses_at_truth(seq, [1], downscale=2, subframes=5, device=str(device), log=lambda m: None,
                                       align=align)
        assert aligned["interval"]["truth"] != result["interval"]["truth"], align
    # at a fitted threshold a scaled contrast is no longer told from the truth; no motion still is
    fitted = tool.losses_at_truth(seq, [1], downscale=1, subframes=17, device=str(device), log=lambda m: None,
                                  align="none", li_gain="fitted")["events"]
    assert fitted["truth"] < fitted["no motion"]
    assert abs(fitted["contrast x2.0"] - fitted["truth"]) < abs(rows["contrast x2.0"] - rows["truth"])
    with pytest.raises(DataError, match="outside"):
        tool.losses_at_truth(seq, [7], log=lambda m: None)
    (seq_dir / "meta.yaml").write_text("name: elsewhere\n")
    assert tool.main([str(seq_dir), "--frames", "1"]) == 2
    assert "motiongs simulate" in capsys.readouterr().err


def test_kept_pixel_boxes_are_centred_on_the_kept_source_pixels():
    """On a plane the box mean is the value at the box's centre: the kept (top-left) source pixel of
    each block, away from the replicated borders; the block mean is the block centre's value."""
    import torch

    tool = _tool()
    for s in (2, 3, 4):
        h, w = 5 * s, 6 * s
        y, x = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64),
                              indexing="ij")
        full = torch.stack([0.3 + 0.02 * x + 0.01 * y] * 3, -1)[None]  # [1, H, W, 3]
        boxes = tool.kept_pixel_box_mean(full, s)
        assert boxes.shape == (1, h // s, w // s, 3)
        torch.testing.assert_close(boxes[:, 1:-1, 1:-1], full[:, ::s, ::s][:, 1:-1, 1:-1], rtol=0, atol=1e-12)
        centre = full[:, ::s, ::s] + (s - 1) / 2 * (0.02 + 0.01)
        torch.testing.assert_close(tool.block_mean(full, s), centre, rtol=0, atol=1e-12)

