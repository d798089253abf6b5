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
    result = tool.losses_at_truth(seq, [1], downscale=2, subframes=5, device=str(device), log=lambda m: None)
    for window, rows in result.items():
        assert rows["truth"] < rows["no motion"], window
        assert rows["truth"] < rows["contrast x2.0"], window
        assert "shifted +0.5 exposure" in rows and rows["shifted +0.5 exposure"] != rows["truth"]
    aligned = tool.losses_at_truth(seq, [1], downscale=2, subframes=5, device=str(device), log=lambda m: None,
                                   align=True)
    assert aligned["interval"]["truth"] != result["interval"]["truth"]  # the renders were resampled
    with pytest.raises(DataError, match="outside"):
        tool.losses_at_truth(seq, [7], log=lambda m: None)
    (seq_dir / "meta.yaml").write_text("name: elsewhere\n")
    assert tool.main([str(seq_dir), "--frames", "1"]) == 2
    assert "motiongs simulate" in capsys.readouterr().err
