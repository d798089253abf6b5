import math

import pytest
import torch

from motiongs.slam.config import KeyframeConfig
from motiongs.slam.keyframes import KeyframeWindow, iou, is_new_keyframe, overlap_coefficient


def mask(n, idx):
    m = torch.zeros(n, dtype=torch.bool)
    m[list(idx)] = True
    return m


def test_iou_and_overlap():
    a, b = mask(10, range(0, 6)), mask(10, range(3, 5))
    assert iou(a, b) == 2 / 6
    assert overlap_coefficient(a, b) == 1.0
    assert iou(mask(4, [0, 1]), mask(8, [0, 1, 6])) == 2 / 3  # shorter mask: later Gaussians unseen
    assert overlap_coefficient(mask(3, []), mask(3, [1])) == 0.0


def test_keyframe_rules():
    cfg = KeyframeConfig(overlap=0.9, translation=0.08, min_translation=0.05)
    same, half = mask(10, range(10)), mask(10, range(5))
    assert not is_new_keyframe(same, same, translation=0.01, mean_depth=2.0, cfg=cfg)
    assert is_new_keyframe(same, same, translation=0.2, mean_depth=2.0, cfg=cfg)  # 0.1 x depth > 0.08
    assert is_new_keyframe(half, same, translation=0.12, mean_depth=2.0, cfg=cfg)  # IoU 0.5, moved 0.06
    assert not is_new_keyframe(half, same, translation=0.02, mean_depth=2.0, cfg=cfg)  # no baseline
    # a rotation counts as the overlap clause's baseline only when min_rotation_deg is set
    assert not is_new_keyframe(half, same, translation=0.02, mean_depth=2.0, cfg=cfg, rotation_deg=30.0)
    cfg.min_rotation_deg = 10.0
    assert is_new_keyframe(half, same, translation=0.02, mean_depth=2.0, cfg=cfg, rotation_deg=12.0)
    assert not is_new_keyframe(half, same, translation=0.02, mean_depth=2.0, cfg=cfg, rotation_deg=8.0)
    assert not is_new_keyframe(same, same, translation=0.02, mean_depth=2.0, cfg=cfg, rotation_deg=30.0)  # overlap
    # max_frame_gap: a keyframe that many frames after the last whatever the motion; off at 0
    assert not is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, frames_since=50)
    cfg.max_frame_gap = 4
    assert not is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, frames_since=3)
    assert is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, frames_since=4)
    # min_coverage: a frame the map covers less than that share of is a keyframe; off at 0
    assert not is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, coverage=0.2)
    cfg.min_coverage = 0.9
    assert is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, coverage=0.85)
    assert not is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, coverage=0.95)
    # last_frame: the run's last frame is a keyframe whatever the motion; off by default
    assert not is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, is_last=True)
    cfg.last_frame = True
    assert is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, is_last=True)
    assert not is_new_keyframe(same, same, translation=0.0, mean_depth=2.0, cfg=cfg, is_last=False)


def test_rotation_between_viewmats():
    from motiongs import lie
    from motiongs.slam.system import _angle_deg

    axis = torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64)
    a, b = torch.eye(4, dtype=torch.float64), torch.eye(4, dtype=torch.float64)
    a[:3, :3] = lie.so3_exp(0.2 * axis / axis.norm())
    b[:3, :3] = lie.so3_exp(-0.15 * axis / axis.norm())
    b[:3, 3] = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)  # translation does not count
    assert _angle_deg(a, b) == pytest.approx(math.degrees(0.35), rel=1e-9)


def test_window_evicts_most_redundant_and_protects_newest():
    cfg = KeyframeConfig(window=3, protect_newest=2, cutoff_overlap=0.0)
    w = KeyframeWindow(cfg)
    n = 20
    assert w.add(0, mask(n, range(0, 10))) == []
    assert w.add(1, mask(n, range(4, 14))) == []  # IoU 0.43 with 0, 0.82 with 2
    assert w.add(2, mask(n, range(5, 15))) == []
    # window over size, candidates 0 (neighbour overlap 0.43) and 1 (0.62): 1 is the most redundant
    assert w.add(3, mask(n, range(12, 20))) == [1]
    assert w.ids == [0, 2, 3]
    # the newest two are protected even if they overlap most
    assert w.add(4, mask(n, range(12, 20))) == [0] and w.ids == [2, 3, 4]


def test_window_cutoff_and_remap():
    cfg = KeyframeConfig(window=8, protect_newest=2, cutoff_overlap=0.3)
    w = KeyframeWindow(cfg)
    w.add(0, mask(10, range(0, 3)))
    w.add(1, mask(10, range(0, 5)))
    assert w.add(2, mask(12, range(6, 12))) == [0]  # 0 shares nothing with the newest view
    keep = torch.ones(12, dtype=torch.bool)
    keep[[0, 11]] = False
    w.remap(keep)
    assert w.visible[1].tolist() == [True] * 4 + [False] * 6
    assert w.visible[2].sum() == 5
