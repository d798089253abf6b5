"""tools/scan_at_truth.py: the tracker's two loss terms around the true exposure at a true-pose map."""

import math

from conftest import load_tool, true_pose_map

from motiongs.slam.config import load_config


def test_scan_at_truth_evaluates_both_terms_around_the_truth(tmp_path, device, capsys):
    """Every axis is scanned at every shift; A2 has an event term and A1 none; the zero shift is the
    same exposure on every axis; a shift changes the loss; a frame outside the sequence is named."""
    seq_dir, seq, built = true_pose_map(tmp_path, device)
    tool, gmap = load_tool("scan_at_truth"), built["map"]
    shifts, turns, spans = (-0.01, 0.0, 0.01), (-0.02, 0.0, 0.02), (0.5, 1.0, 2.0)
    (row,) = tool.scan(seq, load_config("ablation/a2.yaml", ["blur.n0=3"]), gmap, device, [1], shifts, turns, spans)
    assert row["frame"] == 1 and set(row["axes"]) == {"x", "y", "z", "rx", "ry", "rz", "span"}
    cells = [c for axis in row["axes"].values() for c in axis]
    assert [c[0] for c in row["axes"]["x"]] == list(shifts) and [c[0] for c in row["axes"]["rz"]] == list(turns)
    assert all(math.isfinite(c[1]) and c[1] > 0 and c[2] is not None and math.isfinite(c[2]) for c in cells)
    zero = row["axes"]["x"][1]  # the unshifted exposure, whichever axis (the span's 1 rebuilt from its twist)
    assert all(math.isclose(axis[1][k], zero[k], rel_tol=1e-5) for axis in row["axes"].values() for k in (1, 2))
    assert row["axes"]["x"][0][1] != row["axes"]["x"][1][1] and row["axes"]["ry"][0][1] != row["axes"]["ry"][1][1]
    assert row["axes"]["span"][0][1] != row["axes"]["span"][1][1]
    (plain,) = tool.scan(seq, load_config("ablation/a1.yaml", ["blur.n0=3"]), gmap, device, [1], shifts)
    assert all(c[2] is None for axis in plain["axes"].values() for c in axis)
    gmap.save_ply(tmp_path / "map.ply")  # --map: the saved map, no map built; every axis printed
    assert tool.main([str(seq_dir), "--frames", "1", "--map", str(tmp_path / "map.ply"), "--device", str(device),
                      "--set", "blur.n0=3"]) == 0
    printed = capsys.readouterr().out
    assert "frame 1:" in printed and all(f"  {a}: L_photo lowest at" in printed for a in tool.AXES), printed
    assert "deg" in printed.split("  rx:")[1].splitlines()[0] and "L_LI at" in printed
    ratio = tool.rise_ratio(row["axes"]["ry"])  # L_LI's rise over L_photo's, from the cells themselves
    photo, event = [c[1] for c in row["axes"]["ry"]], [c[2] for c in row["axes"]["ry"]]
    assert math.isclose(ratio, (max(event) - min(event)) / (max(photo) - min(photo)), rel_tol=1e-9) and ratio > 0
    assert "x L_photo's)" in printed and "L_LI's rise over L_photo's on the pose axes: mean" in printed
    assert tool.main([str(seq_dir), "--frames", "1", "--map", str(tmp_path / "map.ply"), "--true-bend"]) == 1
    assert "--true-bend needs the bent path" in capsys.readouterr().err
    quad = load_config("ablation/a2.yaml", ["blur.n0=3", "blur.motion_model=quadratic"])
    (bent,) = tool.scan(seq, quad, gmap, device, [1], shifts, turns, spans, true_bend=True)
    assert bent["axes"]["span"][1][1] != row["axes"]["span"][1][1]  # the path through the true mid pose
    assert tool.main([str(seq_dir), "--frames", "7", "--iters", "1", "--device", str(device),
                      "--set", "mapping.final_refine_iters=0"]) == 1
    assert "frame 7 outside 0..3" in capsys.readouterr().err
