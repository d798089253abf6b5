"""Non-finite gradients, zeroed before an optimiser step.

One NaN in a gradient (a degenerate Gaussian, a pixel where a render divides by almost zero) would
otherwise enter Adam's moment estimates and from there every later step of that parameter: a pose
turns NaN, the map renders NaN wherever it is seen, and a run of minutes ends with a trajectory of
NaNs (seen once on a GPU, A5 with 300 global BA iterations). Zeroing only the bad entries lets the
rest of the step proceed; the counts stay on the device (no host sync per iteration) and are read
once, at the end of a run, into metrics.json, so a run that needed the guard says so.
"""

from __future__ import annotations

import torch


class NonFiniteGuard:
    """Zeroes non-finite gradient entries in place and counts them per name (the owner: "map",
    "keyframe poses", "tracking poses", ...)."""

    def __init__(self, counts: dict[str, int] | None = None):  # counts: a checkpoint's, to go on from
        self._pending: dict[str, torch.Tensor] = {}  # name -> count tensor on the gradient's device
        self._totals: dict[str, int] = dict(counts or {})

    def zero_(self, name: str, tensors) -> torch.Tensor | None:
        """Zero the non-finite entries of each tensor's .grad (tensors without one are skipped). Returns
        how many this call zeroed (a tensor on the first gradient's device; None without gradients)."""
        zeroed = None
        for t in tensors:
            g = t.grad
            if g is None:
                continue
            bad = ~torch.isfinite(g)
            g.masked_fill_(bad, 0.0)
            n = bad.sum()
            zeroed = n if zeroed is None else zeroed + n.to(zeroed.device)
        if zeroed is not None:
            prev = self._pending.get(name)
            self._pending[name] = zeroed if prev is None else prev + zeroed.to(prev.device)
        return zeroed

    def counts(self) -> dict[str, int]:
        """Zeroed entries per name since the guard was made (one host read of what is pending)."""
        for name, n in self._pending.items():
            self._totals[name] = self._totals.get(name, 0) + int(n)
        self._pending.clear()
        return {k: v for k, v in self._totals.items() if v}
