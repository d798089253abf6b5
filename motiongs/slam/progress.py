"""Live progress of a run: frame, keyframes, Gaussians, fps, the current tracking loss (rich)."""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.live import Live
from rich.table import Table


class Progress:
    """A one-row live table on a terminal; a line every ``every`` frames otherwise (logs, CI)."""

    def __init__(self, title: str, n_frames: int, enabled: bool = True, every: int = 10):
        self.title, self.n_frames, self.every = title, n_frames, every
        self.console = Console(stderr=True)
        self.live = Live(console=self.console, refresh_per_second=4, transient=False) \
            if enabled and sys.stderr.isatty() else None
        self.t0 = time.perf_counter()
        self.note = ""

    def __enter__(self):
        if self.live is not None:
            self.live.__enter__()
        return self

    def __exit__(self, *exc):
        if self.live is not None:
            self.live.__exit__(*exc)

    def message(self, text: str) -> None:
        self.note = text
        self.console.print(f"[dim]{self.title}: {text}[/dim]")

    def update(self, slam, i: int, n_gaussians: int | None = None) -> None:
        rec = slam.state.records[i]
        done = len(slam.state.records)
        fps = done / max(time.perf_counter() - self.t0, 1e-9)
        row = {
            "frame": f"{i + 1}/{self.n_frames}",
            "keyframes": str(len(slam.state.keyframes)),
            "Gaussians": str(n_gaussians if n_gaussians is not None else len(slam.mapper.gmap)),
            "fps": f"{fps:.2f}",
            "track loss": f"{rec.loss:.4f}",
            "inliers": f"{rec.inlier_ratio:.2f}",
            "coverage": f"{rec.coverage:.2f}",
            "failures": str(sum(r.failed for r in slam.state.records.values())),
        }
        if self.live is not None:
            table = Table(title=self.title, title_justify="left")
            for k in row:
                table.add_column(k, justify="right")
            table.add_row(*row.values())
            self.live.update(table)
        elif (i + 1) % self.every == 0 or i + 1 == self.n_frames:
            self.console.print(f"{self.title}: " + "  ".join(f"{k} {v}" for k, v in row.items()))
