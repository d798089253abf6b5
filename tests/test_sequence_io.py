"""Sequence folders: SequenceWriter -> read_sequence round trips, ECD-style folders, every error."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml

from motiongs.data.events_io import write_events
from motiongs.data.images import load_depth
from motiongs.data.sequence import (
    SequenceWriter,
    load_frame_depth,
    load_frame_image,
    load_sharp_image,
    read_sequence,
)
from motiongs.data.tum import Trajectory, quat_wxyz_to_matrix
from motiongs.data.types import Calibration
from motiongs.errors import DataError
from motiongs.events.stream import EventStream

SHARED_DATA = Path(__file__).parents[2] / "shared" / "data"
ECD_EVENTS = SHARED_DATA / "ecd_shapes_first0.79s_events" / "events.txt"
W, H = 24, 18


def _rand(rng, *shape):
    return torch.rand(*shape, generator=rng, dtype=torch.float64).numpy()


def _calib(rng, dist=True) -> Calibration:
    d = (_rand(rng, 5) - 0.5) * 0.1 if dist else np.zeros(5)
    return Calibration(fx=30.0 + _rand(rng, 1)[0], fy=31.0, cx=W / 2 - 0.3, cy=H / 2 + 0.2, width=W, height=H, dist=d)


def _events(rng, n=300, t0=0.0, t1=0.5, width=W, height=H) -> EventStream:
    return EventStream.from_arrays(
        torch.randint(0, width, (n,), generator=rng).numpy(), torch.randint(0, height, (n,), generator=rng).numpy(),
        np.sort(t0 + _rand(rng, n) * (t1 - t0)), torch.randint(0, 2, (n,), generator=rng).numpy() * 2 - 1,
        width, height)


def _trajectory(rng, times) -> Trajectory:
    q = _rand(rng, len(times), 4) - 0.5
    c2w = np.tile(np.eye(4), (len(times), 1, 1))
    c2w[:, :3, :3] = quat_wxyz_to_matrix(q)
    c2w[:, :3, 3] = _rand(rng, len(times), 3) * 2 - 1
    return Trajectory(t=np.asarray(times, dtype=np.float64), c2w=c2w)


def _write(root, rng, n_frames=4, *, events_format="h5", bit_depth=16, meta=None, sharp=True, depth=True):
    calib = _calib(rng)
    times = [0.1 + 0.1 * i + 1e-3 * _rand(rng, 1)[0] for i in range(n_frames)]
    data = {"images": [], "sharp": [], "depth": [], "times": times, "calib": calib}
    writer = SequenceWriter(root, calib, meta or {"contrast_threshold": 0.25, "scene": "unit"},
                            events_format=events_format, bit_depth=bit_depth)
    for t in times:
        img, shp, dep = _rand(rng, H, W, 3), _rand(rng, H, W, 3), 0.5 + 3 * _rand(rng, H, W)
        writer.add_frame(t, t - 0.01, t + 0.015, img, sharp=shp if sharp else None,
                         depth=dep if depth else None)
        data["images"].append(img), data["sharp"].append(shp), data["depth"].append(dep.astype(np.float32))
    data["events"] = _events(rng)
    data["groundtruth"] = _trajectory(rng, times)
    writer.set_events(data["events"])
    writer.set_groundtruth(data["groundtruth"])
    assert writer.close() == Path(root)
    return data


@pytest.mark.parametrize("events_format, bit_depth", [("h5", 16), ("npz", 8), ("txt", 16)])
def test_round_trip(tmp_path, rng, events_format, bit_depth):
    data = _write(tmp_path / "seq", rng, events_format=events_format, bit_depth=bit_depth)
    seq = read_sequence(tmp_path / "seq")
    assert len(seq) == 4
    c, c0 = seq.calib, data["calib"]
    assert (c.fx, c.fy, c.cx, c.cy, c.width, c.height) == (c0.fx, c0.fy, c0.cx, c0.cy, W, H)
    assert np.array_equal(c.dist, c0.dist)
    quant = 0.5 / (255 if bit_depth == 8 else 65535) + 1e-7
    for i, f in enumerate(seq.frames):
        t = data["times"][i]
        assert f.index == i and f.t == t  # timestamps are written to round-trip exactly
        assert (f.t_start, f.t_end) == (t - 0.01, t + 0.015)
        assert np.abs(load_frame_image(seq, f) - data["images"][i]).max() <= quant
        assert np.abs(load_sharp_image(seq, f) - data["sharp"][i]).max() <= quant
        assert np.array_equal(load_frame_depth(seq, f), data["depth"][i])
    ev, ev0 = seq.events, data["events"]
    assert np.array_equal(ev.x, ev0.x) and np.array_equal(ev.y, ev0.y) and np.array_equal(ev.p, ev0.p)
    tol = 5e-10 + 1e-15 if events_format == "txt" else 0.0
    assert np.abs(ev.t - ev0.t).max() <= tol
    assert seq.events_path == tmp_path / "seq" / f"events.{events_format}"
    gt, gt0 = seq.groundtruth, data["groundtruth"]
    assert np.allclose(gt.t, gt0.t, atol=1e-9, rtol=0) and np.allclose(gt.c2w, gt0.c2w, atol=1e-8)
    assert seq.meta["contrast_threshold"] == 0.25 and seq.meta["scene"] == "unit"
    assert seq.meta["image_encoding"] == "linear" and seq.meta["bit_depth"] == bit_depth
    assert seq.meta["exposure_source"] == "exposures.txt"


def test_without_events_loaded_and_optional_parts(tmp_path, rng):
    _write(tmp_path / "seq", rng, sharp=False, depth=False)
    seq = read_sequence(tmp_path / "seq", load_events=False)
    assert seq.events is None and seq.events_path.name == "events.h5"
    assert all(f.sharp_path is None and f.depth_path is None for f in seq.frames)
    assert load_sharp_image(seq, seq.frames[0]) is None and load_frame_depth(seq, seq.frames[0]) is None


def _ecd_folder(root: Path, rng, n=3, with_events=True) -> list[np.ndarray]:
    """A folder laid out as the Event Camera Dataset ships it: 8-bit grayscale frames, no meta."""
    (root / "images").mkdir(parents=True)
    frames = []
    for i in range(n):
        g = (_rand(rng, H, W) * 255).round().astype(np.uint8)
        cv2.imwrite(str(root / "images" / f"frame_{i:08d}.png"), g)
        frames.append(g)
    (root / "images.txt").write_text("".join(f"{1468940145.246898 + 0.05 * i:.6f} images/frame_{i:08d}.png\n"
                                             for i in range(n)))
    (root / "calib.txt").write_text("199.092366 198.829461 132.192071 110.712641 -0.368436 0.150947 "
                                    "-0.000296 -0.000759 0.000000\n")
    (root / "groundtruth.txt").write_text("".join(f"{1468940145.24 + 0.01 * i:.4f} 0.1 0.2 0.3 0 0 0 1\n"
                                                  for i in range(8)))
    if with_events:
        write_events(root / "events.txt", _events(rng, t0=1468940145.2, t1=1468940145.4))
    return frames


def test_ecd_folder_opens_as_it_is(tmp_path, rng):
    frames = _ecd_folder(tmp_path / "ecd", rng)
    seq = read_sequence(tmp_path / "ecd")
    assert len(seq) == 3 and (seq.calib.width, seq.calib.height) == (W, H)
    assert seq.calib.fx == 199.092366 and seq.calib.dist[0] == -0.368436 and seq.calib.distorted
    assert seq.meta["exposure_source"] == "none (zero exposure)"
    assert all(f.t_start == f.t == f.t_end for f in seq.frames)
    img = load_frame_image(seq, seq.frames[1])
    assert img.shape == (H, W, 3) and np.array_equal(img[..., 2], frames[1] / np.float32(255.0))
    assert len(seq.events) == 300 and seq.events.t[0] > 1.4e9 and len(seq.groundtruth) == 8


def test_meta_exposure_centred(tmp_path, rng):
    _ecd_folder(tmp_path / "s", rng)
    (tmp_path / "s" / "meta.yaml").write_text("exposure_s: 0.02\ncontrast_threshold: 0.3\n")
    seq = read_sequence(tmp_path / "s")
    f = seq.frames[2]
    assert f.exposure == pytest.approx(0.02) and f.t_mid == pytest.approx(f.t)
    assert seq.meta["exposure_source"] == "meta.yaml exposure_s"


def test_sharp_subset_matched_by_time(tmp_path, rng):
    _write(tmp_path / "s", rng, sharp=True)
    lines = (tmp_path / "s" / "sharp.txt").read_text().splitlines()
    (tmp_path / "s" / "sharp.txt").write_text(lines[1] + "\n" + lines[3] + "\n")
    seq = read_sequence(tmp_path / "s", load_events=False)
    assert [f.sharp_path is not None for f in seq.frames] == [False, True, False, True]
    assert seq.frames[3].sharp_path.name == "frame_00000003.png"
    (tmp_path / "s" / "sharp.txt").write_text("99.0 sharp/frame_00000001.png\n")
    with pytest.raises(DataError, match="matches no frame's time"):
        read_sequence(tmp_path / "s", load_events=False)


def test_real_ecd_events_in_a_sequence(tmp_path, rng):
    if not ECD_EVENTS.is_file():
        pytest.skip("shared data folder absent")
    root = tmp_path / "real"
    (root / "images").mkdir(parents=True)
    cv2.imwrite(str(root / "images" / "f0.png"), np.zeros((180, 240), np.uint8))
    (root / "images.txt").write_text("0.4 images/f0.png\n")
    (root / "calib.txt").write_text("199.1 198.8 132.2 110.7\n")
    (root / "events.txt").symlink_to(ECD_EVENTS)  # linked, never copied
    seq = read_sequence(root)
    assert len(seq.events) == 34_634 and (seq.events.width, seq.events.height) == (240, 180)


# ---------------------------------------------------------------------------------------------------
# errors: each names the file and the problem

def _expect(root, file, problem, **kw):
    with pytest.raises(DataError) as e:
        read_sequence(root, **kw)
    assert problem in str(e.value), str(e.value)
    assert e.value.path is not None and e.value.path.name == file, str(e.value)


def test_missing_folder_and_files(tmp_path, rng):
    _expect(tmp_path / "none", "none", "sequence folder not found")
    (tmp_path / "empty").mkdir()
    _expect(tmp_path / "empty", "images.txt", "file not found")
    _ecd_folder(tmp_path / "s", rng)
    (tmp_path / "s" / "calib.txt").unlink()
    _expect(tmp_path / "s", "calib.txt", "file not found")


F0 = "0.1 images/frame_00000000.png\n"


@pytest.mark.parametrize("file, text, problem", [
    ("images.txt", F0 + "0.2 images/nothere.png\n", "line 2: image images/nothere.png not found"),
    ("images.txt", F0 + "0.1 images/frame_00000001.png\n", "line 2: timestamp 0.1 does not increase"),
    ("images.txt", "abc images/frame_00000000.png\n", "line 1: not a number: 'abc'"),
    ("images.txt", "0.1\n", "line 1: expected 't path', got 1 values"),
    ("images.txt", "# nothing\n", "file is empty"),
    ("calib.txt", "199.0 198.0 132.0\n", "line 1: expected 'fx fy cx cy [k1 k2 p1 p2 k3]', got 3 values"),
    ("calib.txt", "199.0 198.0 nan 110.0\n", "line 1: 'nan' is not finite"),
    ("calib.txt", "-1 198.0 132.0 110.0\n", "focal lengths must be positive"),
    ("calib.txt", "1 1 1 1\n2 2 2 2\n", "line 2: expected one line of intrinsics, found 2"),
    ("exposures.txt", "0.0 0.01\n0.1 0.11\n", "has 2 exposures for 3 frames in images.txt"),
    ("exposures.txt", "0.0 0.01\n0.1 0.09\n0.2 0.21\n", "line 2: exposure ends (0.09) before it starts (0.1)"),
    ("meta.yaml", "width: [1, 2\n", "not valid YAML"),
    ("meta.yaml", "- a list\n", "must be a mapping"),
    ("meta.yaml", "width: -3\n", "width must be a positive integer"),
    ("meta.yaml", "exposure_s: -0.01\n", "exposure_s must be a non-negative number"),
    ("meta.yaml", "contrast_threshold: 0\n", "contrast_threshold must be a positive number"),
    ("meta.yaml", "image_encoding: log\n", "image_encoding must be one of"),
    ("meta.yaml", "events: events_missing.h5\n", "events file events_missing.h5 not found"),
    ("groundtruth.txt", "0.1 0 0 0 0 0 0 1\n0.2 nan 0 0 0 0 0 1\n", "pose 1 contains NaN"),
    ("sharp.txt", "0.1 sharp/none.png\n", "line 1: image sharp/none.png not found"),
])
def test_malformed_files(tmp_path, rng, file, text, problem):
    _ecd_folder(tmp_path / "s", rng)
    (tmp_path / "s" / file).write_text(text)
    _expect(tmp_path / "s", file, problem)


def test_image_size_disagrees_with_meta(tmp_path, rng):
    _ecd_folder(tmp_path / "s", rng)
    (tmp_path / "s" / "meta.yaml").write_text(f"width: {W + 1}\nheight: {H}\n")
    _expect(tmp_path / "s", "frame_00000000.png", f"image is {W}x{H}, meta.yaml says {W + 1}x{H}")


def test_events_outside_the_image(tmp_path, rng):
    _ecd_folder(tmp_path / "s", rng, with_events=False)
    write_events(tmp_path / "s" / "events.txt", _events(rng, width=W + 10, height=H))
    ev = read_sequence(tmp_path / "s", load_events=False)
    assert ev.events is None
    with pytest.raises(DataError, match=r"outside the sensor \(width 24\)") as e:
        read_sequence(tmp_path / "s")
    assert e.value.path.name == "events.txt"


def test_writer_rejects_bad_input(tmp_path, rng):
    calib = _calib(rng)
    w = SequenceWriter(tmp_path / "w", calib, {})
    with pytest.raises(ValueError, match="the camera is 24x18"):
        w.add_frame(0.0, 0.0, 0.01, np.zeros((H + 1, W, 3)))
    with pytest.raises(ValueError, match="bad frame times"):
        w.add_frame(0.0, 0.02, 0.01, np.zeros((H, W, 3)))
    w.add_frame(0.1, 0.09, 0.11, np.zeros((H, W, 3)))
    with pytest.raises(ValueError, match="frame times must increase"):
        w.add_frame(0.1, 0.1, 0.12, np.zeros((H, W, 3)))
    with pytest.raises(ValueError, match="events are 30x18"):
        w.set_events(_events(rng, width=30))
    with pytest.raises(ValueError, match="events_format"):
        SequenceWriter(tmp_path / "x", calib, {}, events_format="aedat4")
    with pytest.raises(ValueError, match="at least one frame"):
        SequenceWriter(tmp_path / "y", calib, {}).close()


def test_writer_meta_is_plain_yaml(tmp_path, rng):
    _write(tmp_path / "s", rng, meta={"seed": np.int64(7), "speed": np.float32(0.5), "size": np.array([1, 2])})
    meta = yaml.safe_load((tmp_path / "s" / "meta.yaml").read_text())
    assert meta["seed"] == 7 and meta["speed"] == 0.5 and meta["size"] == [1, 2]
    assert meta["width"] == W and meta["height"] == H and meta["events"] == "events.h5"
    assert load_depth(tmp_path / "s" / "depth" / "frame_00000000.npy").shape == (H, W)


def test_context_manager_and_empty_event_stream(tmp_path, rng):
    calib = _calib(rng)
    with SequenceWriter(tmp_path / "static", calib, {}, events_format="npz") as w:
        w.add_frame(0.0, 0.0, 0.01, _rand(rng, H, W, 3))
        w.set_events(EventStream.empty(W, H))  # a static camera sees nothing
    seq = read_sequence(tmp_path / "static")
    assert len(seq.events) == 0 and (seq.events.width, seq.events.height) == (W, H)
    assert seq.meta["n_events"] == 0
    w = SequenceWriter(tmp_path / "t", calib, {}, events_format="txt")
    w.add_frame(0.0, 0.0, 0.01, _rand(rng, H, W, 3))
    w.set_events(EventStream.empty(W, H))
    with pytest.raises(ValueError, match="empty event stream needs"):
        w.close()


def test_event_count_checked_against_meta(tmp_path, rng):
    _write(tmp_path / "s", rng)
    meta = yaml.safe_load((tmp_path / "s" / "meta.yaml").read_text())
    meta["n_events"] = 299  # as if the events file were truncated or replaced
    (tmp_path / "s" / "meta.yaml").write_text(yaml.safe_dump(meta))
    _expect(tmp_path / "s", "events.h5", "has 300 events, meta.yaml says 299")
    meta["n_events"] = -1
    (tmp_path / "s" / "meta.yaml").write_text(yaml.safe_dump(meta))
    _expect(tmp_path / "s", "meta.yaml", "n_events must be a non-negative integer")


def test_image_paths_with_spaces(tmp_path, rng):
    _ecd_folder(tmp_path / "s", rng)
    (tmp_path / "s" / "images" / "frame_00000000.png").rename(tmp_path / "s" / "images" / "first frame.png")
    text = (tmp_path / "s" / "images.txt").read_text().replace("frame_00000000.png", "first frame.png")
    (tmp_path / "s" / "images.txt").write_text(text)
    seq = read_sequence(tmp_path / "s", load_events=False)
    assert seq.frames[0].image_path.name == "first frame.png"
