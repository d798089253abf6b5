"""tools/event_density.py: events per pixel and per pixel of blur over a sequence's exposures."""

import numpy as np
import pytest
from conftest import load_tool

from motiongs.data.sequence import SequenceWriter
from motiongs.data.types import Calibration
from motiongs.events.stream import EventStream

W, H = 8, 4


def _sequence(root, counts, blur, rng):
    """Frames 0.1 s apart with 0.05 s exposures; ``counts[i]`` events inside exposure i and 5 between exposures."""
    g = np.random.default_rng(int(rng.initial_seed()) % 2**32)
    t = []
    for i, n in enumerate(counts):
        t += list(0.1 * i + 0.05 * g.uniform(0.001, 0.999, n))  # inside [0.1 i, 0.1 i + 0.05]
        t += list(0.1 * i + 0.05 + 0.05 * g.uniform(0.001, 0.999, 5))  # between exposures: not counted
    t = np.sort(np.array(t))
    m = len(t)
    events = EventStream.from_arrays(g.integers(0, W, m), g.integers(0, H, m), t, g.integers(0, 2, m), W, H)
    with SequenceWriter(root, Calibration(10.0, 10.0, W / 2, H / 2, W, H), {"blur_px_per_frame": blur}) as wr:
        for i in range(len(counts)):
            wr.add_frame(0.1 * i + 0.025, 0.1 * i, 0.1 * i + 0.05, np.full((H, W, 3), 0.5, np.float32))
        wr.set_events(events)
    return root


def test_counts_the_events_inside_each_exposure(tmp_path, rng):
    tool = load_tool("event_density")
    counts, blur = [64, 32, 96], [2.0, 4.0, 3.0]
    seq = _sequence(tmp_path / "seq", counts, blur, rng)
    d = tool.event_density(seq)
    per_px = np.array(counts) / (W * H)  # 2, 1, 3 events a pixel
    assert d["frames"] == 3 and d["events_per_px"] == pytest.approx(per_px.mean())
    assert d["blur_px_mean"] == pytest.approx(3.0)
    assert d["events_per_px_per_blur_px"] == pytest.approx(np.mean(per_px / np.array(blur)))
    assert tool.event_density(seq, frames=1)["events_per_px"] == pytest.approx(2.0)


def test_a_sequence_without_blur_lengths_is_an_error(tmp_path, rng, capsys):
    tool = load_tool("event_density")
    seq = _sequence(tmp_path / "seq", [10, 10], [], rng)
    assert tool.main([str(seq)]) == 1
    err = capsys.readouterr().err
    assert "meta.yaml" in err and "blur_px_per_frame" in err
