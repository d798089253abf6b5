"""Sequences, frames, calibration, trajectories and event files: types, readers and the writer."""

from motiongs.data.events_io import read_events, write_events
from motiongs.data.images import load_depth, load_image, save_depth, save_image
from motiongs.data.sequence import (
    SequenceWriter,
    load_frame_depth,
    load_frame_image,
    load_sharp_image,
    read_sequence,
)
from motiongs.data.tum import Trajectory, read_tum, write_tum
from motiongs.data.types import Calibration, Frame, Sequence

__all__ = [
    "Calibration", "Frame", "Sequence", "SequenceWriter", "Trajectory", "load_depth", "load_frame_depth",
    "load_frame_image", "load_image", "load_sharp_image", "read_events", "read_sequence", "read_tum",
    "save_depth", "save_image", "write_events", "write_tum",
]
