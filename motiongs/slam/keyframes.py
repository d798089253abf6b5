"""Keyframe selection and the bounded keyframe window (paper, Mapping: Keyframe Selection).

A Gaussian is *visible* in a view when it was blended into at least one pixel with transmittance
above 0.5 (the rasterizer's ``n_touched > 0``). Visibility sets are boolean masks over the Gaussians
of the map at the time they were measured; they are re-indexed whenever the map is pruned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from motiongs.slam.config import KeyframeConfig


def iou(a: torch.Tensor, b: torch.Tensor) -> float:
    """Intersection over union of two visibility masks [N] (Gaussians added later count as unseen)."""
    a, b = _same_length(a, b)
    union = int((a | b).sum())
    return int((a & b).sum()) / union if union else 1.0


def overlap_coefficient(a: torch.Tensor, b: torch.Tensor) -> float:
    """|A and B| / min(|A|, |B|) of two visibility masks [N] (MonoGS' window cutoff)."""
    a, b = _same_length(a, b)
    smaller = min(int(a.sum()), int(b.sum()))
    return int((a & b).sum()) / smaller if smaller else 0.0


def _same_length(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    n = max(len(a), len(b))
    pad = lambda m: torch.cat([m.bool(), m.new_zeros(n - len(m), dtype=torch.bool)]) if len(m) < n else m.bool()
    return pad(a), pad(b)


def is_new_keyframe(visible: torch.Tensor, kf_visible: torch.Tensor, translation: float, mean_depth: float,
                    cfg: KeyframeConfig, rotation_deg: float = 0.0, frames_since: int = 0,
                    coverage: float = 1.0, is_last: bool = False) -> bool:
    """Paper: insert when the IoU of visible Gaussians with the last keyframe drops below tau_overlap,
    or when the camera moved more than tau_trans x mean depth. As in MonoGS, the overlap clause also
    needs a minimal baseline (min_translation x mean depth, or with ``cfg.min_rotation_deg`` > 0 that
    many degrees of rotation), so that a camera standing still in front of a changing map (Gaussians
    being added) does not spawn keyframes. With ``cfg.max_frame_gap`` > 0, a frame that many frames
    (``frames_since``) after the last keyframe is one whatever the motion, and with
    ``cfg.min_coverage`` > 0 so is a frame whose view the map covers less (``coverage``, the tracker's
    share of covered informative pixels), and with ``cfg.last_frame`` the run's last frame (``is_last``)."""
    moved = translation / max(mean_depth, 1e-9)
    if (moved > cfg.translation or 0 < cfg.max_frame_gap <= frames_since or coverage < cfg.min_coverage
            or (cfg.last_frame and is_last)):
        return True
    baseline = moved > cfg.min_translation or 0 < cfg.min_rotation_deg < rotation_deg
    return baseline and iou(visible, kf_visible) < cfg.overlap


@dataclass
class KeyframeWindow:
    """The keyframes the window bundle adjustment optimises, oldest first, with their visibility."""

    cfg: KeyframeConfig
    ids: list[int] = field(default_factory=list)  # keyframe numbers (index into the mapper's list)
    visible: dict[int, torch.Tensor] = field(default_factory=dict)  # id -> [N] bool

    def add(self, kf_id: int, visible: torch.Tensor) -> list[int]:
        """Insert the newest keyframe and evict as needed; returns the evicted ids.

        Two rules: MonoGS' cutoff (a non-protected keyframe whose overlap coefficient with the newest
        is below cutoff_overlap no longer constrains the current view and leaves), then the paper's
        bound: while the window is over size, the non-protected keyframe with the highest overlap with
        its neighbours (mean IoU with the previous and next keyframe in the window) is the most
        redundant one and goes, which keeps the views diverse.
        """
        self.ids.append(kf_id)
        self.visible[kf_id] = visible.bool()
        evicted = []
        newest = self.visible[kf_id]
        for i in self._candidates():
            if overlap_coefficient(self.visible[i], newest) < self.cfg.cutoff_overlap:
                evicted.append(self._remove(i))
        while len(self.ids) > self.cfg.window:
            candidates = self._candidates()
            scores = [self.neighbour_overlap(i) for i in candidates]
            evicted.append(self._remove(candidates[max(range(len(scores)), key=scores.__getitem__)]))
        return evicted

    def neighbour_overlap(self, kf_id: int) -> float:
        pos = self.ids.index(kf_id)
        neighbours = [self.ids[j] for j in (pos - 1, pos + 1) if 0 <= j < len(self.ids)]
        if not neighbours:
            return 0.0
        return sum(iou(self.visible[kf_id], self.visible[j]) for j in neighbours) / len(neighbours)

    def remap(self, keep: torch.Tensor) -> None:
        """The map kept only the Gaussians where ``keep`` [N] is true: re-index the visibility masks.
        Masks measured on a shorter (older) map are padded first: newer Gaussians were unseen."""
        n = len(keep)
        for i, m in self.visible.items():
            m = torch.cat([m, m.new_zeros(n - len(m))]) if len(m) < n else m
            self.visible[i] = m[keep]

    def _candidates(self) -> list[int]:
        return self.ids[: max(0, len(self.ids) - self.cfg.protect_newest)]

    def _remove(self, kf_id: int) -> int:
        self.ids.remove(kf_id)
        del self.visible[kf_id]
        return kf_id
