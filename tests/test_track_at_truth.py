"""tools/track_at_truth.py: the trackers alone against a map built at a simulated sequence's true poses."""

import math

from conftest import load_tool

from motiongs.cli import main as motiongs_main
from motiongs.data.sequence import read_sequence
from motiongs.slam.config import load_config


def test_track_at_truth_localises_against_the_true_map(tmp_path, device, capsys):
    """A map from the sharp frames at the true poses; a tracker that does not move (0 iterations) keeps
    frame 0's true exposure poses, so its error there is 0; the A1 tracker reports every frame's error and
    the motion inside the exposures; a bad frame count is named."""
    seq_dir = tmp_path / "seq"
    assert motiongs_main(["simulate", str(seq_dir), "--frames", "4", "--size", "32x24", "--device", str(device),
                          "--set", "scene.texture_size=16"]) == 0
    tool = load_tool("track_at_truth")
    seq = read_sequence(seq_dir)
    map_cfg = load_config("ablation/a0.yaml", ["mapping.pose_window=0", "system.depth_input=true",
                                               "system.input=sharp", "mapping.final_refine_iters=5"])
    built = tool.MAP_AT_TRUTH.map_at_truth(seq, map_cfg, device, [0, 2], [], iters=5, log=lambda m: None)
    assert math.isnan(built["mean"]) and len(built["map"]) > 0  # no eval frames: a map to track against
    still = tool.track_at_truth(seq, load_config("ablation/a1.yaml", ["tracking.iters=0"]), built["map"], device, 4)
    assert still["trans_cm"][0] < 1e-4 and still["rot_deg"][0] < 1e-3
    result = tool.track_at_truth(seq, load_config("ablation/a1.yaml", ["tracking.iters=10"]), built["map"], device, 4)
    assert len(result["trans_cm"]) == len(result["rot_deg"]) == 4
    assert all(math.isfinite(e) for e in result["trans_cm"] + result["rot_deg"])
    assert result["motion"]["n_frames"] == 4 and result["motion"]["rot_err_deg_median"] is not None
    assert tool.main([str(seq_dir), "--frames", "9", "--iters", "1", "--variants", "a0", "--device", str(device)]) == 2
    assert "--frames must lie in 1..4" in capsys.readouterr().err
