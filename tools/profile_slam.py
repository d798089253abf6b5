"""Where does one SLAM run spend its time? Runs the system sequentially on the first frames of a
sequence, alone on the device, and prints the wall time of each phase per call (tracking per frame
and per iteration, window BA per iteration, keyframe insertion, event association, rasterizer calls)
and the host functions with the most own time (cProfile: on a GPU, synchronisation waits show up
as the own time of the call that reads a value back).

    python tools/profile_slam.py SEQ --config ablation/a5.yaml --frames 12 [--set system.downscale=2]

The SLAM throughput section of docs/benchmarks.md is measured with it.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import signal
import time
from collections import defaultdict

import torch

from motiongs import render
from motiongs.data.sequence import read_sequence
from motiongs.slam import exposure, mapper, tracker
from motiongs.slam.config import load_config
from motiongs.slam.system import SLAM
from motiongs.warp_bridge import resolve_device


class PhaseTimer:
    """Wraps functions so that each call's wall time (device synchronised before and after, so the
    time is the call's own work) adds to its phase."""

    def __init__(self, device: torch.device):
        self.device = device
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._depth = 0

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    def wrap(self, owner, name: str, phase: str) -> None:
        fn = getattr(owner, name)

        def timed(*args, **kwargs):
            self._sync()
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self._sync()
                self.seconds[phase] += time.perf_counter() - t0
                self.calls[phase] += 1

        setattr(owner, name, timed)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("seq", help="sequence folder (motiongs simulate)")
    p.add_argument("--config", default="motiongs.yaml")
    p.add_argument("--frames", type=int, default=12)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    p.add_argument("--device", default="auto")
    p.add_argument("--top", type=int, default=25, help="host functions listed by own time")
    args = p.parse_args(argv)
    cfg = load_config(args.config, [f"system.max_frames={args.frames}", "system.sequential=true",
                                    "mapping.final_refine_iters=0", *args.set])
    device = resolve_device(args.device)
    slam = SLAM(read_sequence(args.seq), cfg, device)

    timer = PhaseTimer(device)
    timer.wrap(tracker.Tracker, "track", "track (per frame)")
    timer.wrap(mapper.Mapper, "optimise", "mapping optimise (per call)")
    timer.wrap(mapper.Mapper, "add_keyframe", "add_keyframe")
    timer.wrap(exposure, "prepare_exposure", "prepare_exposure (association)")
    calls = defaultdict(int)
    raster = render.rasterization

    def counted(*a, **k):
        calls["rasterization"] += 1
        return raster(*a, **k)

    render.rasterization = counted
    # `timeout` (SIGTERM) or Ctrl-C stops the run early and still prints what was measured so far
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    try:
        slam.run()
    except KeyboardInterrupt:
        print("stopped early: the numbers below cover the frames done so far")
    prof.disable()
    wall = time.perf_counter() - t0
    state = slam.state

    recs = [r for i, r in sorted(state.records.items()) if i > 0]
    track_iters = sum(r.iters for r in recs)
    ba_iters = slam.mapper.iteration
    card = f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else ""
    print(f"{args.seq}: {slam.width}x{slam.height}, {cfg.system.max_frames} frames, config {args.config} "
          f"{args.set}, device {device}{card}")
    print(f"wall {wall:.1f} s, {len(state.keyframes)} keyframes, {len(slam.mapper.gmap)} Gaussians, "
          f"{track_iters} tracking iterations, {ba_iters} BA iterations, {calls['rasterization']} rasterizer calls")
    if device.type == "cuda":
        print(f"peak device memory {torch.cuda.max_memory_allocated(device) / 2**30:.2f} GiB")
    print("phase                              calls   total [s]   per call [ms]")
    for phase in sorted(timer.seconds):
        s, c = timer.seconds[phase], timer.calls[phase]
        print(f"{phase:34s} {c:6d} {s:10.2f} {1e3 * s / max(c, 1):14.1f}")
    track_s = timer.seconds["track (per frame)"]
    map_s = timer.seconds["mapping optimise (per call)"]
    print(f"per tracking iteration: {1e3 * track_s / max(track_iters, 1):.2f} ms; "
          f"per BA iteration: {1e3 * map_s / max(ba_iters, 1):.2f} ms (includes association and densify)")
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(args.top)
    print(out.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
