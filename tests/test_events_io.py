"""Event files: each reader on small generated files, the writer's round trips, every validation
error, and the real recordings of ../shared/data (skipped when that folder is absent)."""

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from motiongs.data.events_io import read_events, write_events
from motiongs.errors import DataError
from motiongs.events.stream import EventStream

SHARED_DATA = Path(__file__).parents[2] / "shared" / "data"
ECD_EVENTS = SHARED_DATA / "ecd_shapes_first0.79s_events" / "events.txt"
AEDAT4_FILE = SHARED_DATA / "tonic_sample_aedat4" / "sample.aedat4"


def random_events(rng, n=500, width=40, height=30, duration=0.2) -> EventStream:
    x = torch.randint(0, width, (n,), generator=rng).numpy()
    y = torch.randint(0, height, (n,), generator=rng).numpy()
    t = np.sort(torch.rand(n, generator=rng, dtype=torch.float64).numpy() * duration) + 1.0
    p = torch.randint(0, 2, (n,), generator=rng).numpy() * 2 - 1
    return EventStream.from_arrays(x, y, t, p, width, height)


def _write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------------
# the stream type

def test_from_arrays_dtypes_and_polarity_conventions(rng):
    ev = random_events(rng)
    assert ev.x.dtype == np.int32 and ev.y.dtype == np.int32
    assert ev.t.dtype == np.float64 and ev.p.dtype == np.int8
    assert set(np.unique(ev.p)) <= {-1, 1}
    p01 = (ev.p > 0).astype(np.uint8)
    ev01 = EventStream.from_arrays(ev.x, ev.y, ev.t, p01, ev.width, ev.height)
    assert np.array_equal(ev01.p, ev.p)
    evb = EventStream.from_arrays(ev.x, ev.y, ev.t, p01.astype(bool), ev.width, ev.height)
    assert np.array_equal(evb.p, ev.p)
    assert ev.on_fraction == pytest.approx(np.mean(ev.p > 0))


def test_window_includes_both_ends():
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.3, 0.4])
    ev = EventStream.from_arrays(np.zeros(6), np.zeros(6), t, np.ones(6), 1, 1)
    assert ev.window(0.1, 0.3) == slice(1, 5)
    assert len(ev.slice(0.1, 0.3)) == 4 and len(ev.slice(0.31, 0.39)) == 0
    assert len(ev.slice(-1, 0.0)) == 1


def test_downscaled_events_carry_where_their_pixels_were_seen():
    """downscaled keeps one source pixel per block and records its offset from the block's centre;
    twice by 2 is once by 4 (same events, same offset), and slices keep it."""
    m, rng = 400, np.random.default_rng()
    e = EventStream.from_arrays(rng.integers(0, 16, m), rng.integers(0, 12, m), np.sort(rng.random(m)),
                                rng.integers(0, 2, m), 16, 12)
    assert e.pixel_offset == 0.0
    half = e.downscaled(2, 8, 6)
    assert half.pixel_offset == 0.25 and half.slice(0.2, 0.6).pixel_offset == 0.25
    quarter, twice = e.downscaled(4, 4, 3), half.downscaled(2, 4, 3)
    assert quarter.pixel_offset == twice.pixel_offset == 3 / 8
    for col in ("x", "y", "t", "p"):
        assert np.array_equal(getattr(quarter, col), getattr(twice, col))
    # the kept source pixel's centre (4 u + 1/2 in source pixels) is at u + 1/2 - o in working pixels
    assert (4 * 0 + 0.5) / 4 == 0 + 0.5 - quarter.pixel_offset
    # the sensor's own stream stays reachable (events.li_resolution = sensor), sliced alongside
    assert e.source is None and e.source_scale == 1
    assert half.source is e and half.source_scale == 2 and twice.source is e and twice.source_scale == 4
    part = half.slice(0.2, 0.6)
    assert part.source_scale == 2 and np.array_equal(part.source.t, e.slice(0.2, 0.6).t)
    assert len(part.source) > len(part)  # every event of the window, not one source pixel per block


def test_to_torch_on_device_relative_times(rng, device):
    ev = random_events(rng)
    ev = EventStream(ev.x, ev.y, ev.t + 1.6e9, ev.p, ev.width, ev.height)  # epoch seconds
    cols = ev.to_torch(device)
    assert all(c.device.type == device.type for c in cols.values())
    assert cols["x"].dtype == torch.int32 and cols["t"].dtype == torch.float32
    assert cols["t"][0].item() == 0.0
    err = np.abs(cols["t"].cpu().numpy().astype(np.float64) - (ev.t - ev.t[0])).max()
    assert err < 1e-7  # float32 relative to the first event keeps sub-microsecond precision
    assert np.array_equal(cols["p"].cpu().numpy(), ev.p.astype(np.float32))
    t_ref = float(ev.t[10])
    assert ev.to_torch(device, t_ref=t_ref)["t"][10].item() == 0.0


def test_size_inferred_when_unknown():
    ev = EventStream.from_arrays([3, 7], [2, 5], [0.0, 1.0], [1, 0])
    assert (ev.width, ev.height) == (8, 6)


# ---------------------------------------------------------------------------------------------------
# writer round trips

@pytest.mark.parametrize("suffix", [".h5", ".npz", ".txt"])
def test_round_trip(tmp_path, rng, suffix):
    ev = random_events(rng)
    path = write_events(tmp_path / f"events{suffix}", ev)
    back = read_events(path, ev.width, ev.height)
    assert np.array_equal(back.x, ev.x) and np.array_equal(back.y, ev.y) and np.array_equal(back.p, ev.p)
    assert (back.width, back.height) == (ev.width, ev.height)
    if suffix == ".txt":  # ECD text keeps 9 decimals (nanoseconds)
        assert np.abs(back.t - ev.t).max() <= 5e-10 + 1e-15
    else:
        assert np.array_equal(back.t, ev.t)


def test_h5_and_npz_state_their_size(tmp_path, rng):
    ev = random_events(rng, width=64, height=48)
    for suffix in (".h5", ".npz"):
        back = read_events(write_events(tmp_path / f"e{suffix}", ev))
        assert (back.width, back.height) == (64, 48)
        with pytest.raises(DataError, match="states sensor width 64, expected 50"):
            read_events(tmp_path / f"e{suffix}", width=50, height=48)


def test_text_written_ecd_style(tmp_path):
    ev = EventStream.from_arrays([1, 2], [3, 4], [0.5, 0.75], [-1, 1], 10, 10)
    write_events(tmp_path / "e.txt", ev)
    assert (tmp_path / "e.txt").read_text().splitlines() == ["0.500000000 1 3 0", "0.750000000 2 4 1"]


# ---------------------------------------------------------------------------------------------------
# readers on small generated files

def test_ecd_text_comments_blank_lines_header_and_commas(tmp_path):
    path = _write_text(tmp_path / "e.txt", "# a comment\n\n0.1 1 2 0\n0.2 3 4 1\n\n0.3 5 6 1\n")
    ev = read_events(path)
    assert np.array_equal(ev.t, [0.1, 0.2, 0.3]) and np.array_equal(ev.p, [-1, 1, 1])
    assert np.array_equal(ev.x, [1, 3, 5]) and np.array_equal(ev.y, [2, 4, 6])
    ev = read_events(_write_text(tmp_path / "h.txt", "240 180\n0.1 239 179 1\n"))
    assert (ev.width, ev.height) == (240, 180)
    ev = read_events(_write_text(tmp_path / "c.txt", "0.1,1,2,0\n0.2,3,4,1\n"))
    assert np.array_equal(ev.x, [1, 3]) and np.array_equal(ev.p, [-1, 1])
    (tmp_path / "crlf.txt").write_bytes(b"0.1 1 2 0\r\n0.2 3 4 1\r\n")
    assert np.array_equal(read_events(tmp_path / "crlf.txt").t, [0.1, 0.2])


def test_text_microseconds_detected(tmp_path):
    ev = read_events(_write_text(tmp_path / "us.txt", "1000 1 1 1\n2500 2 2 0\n"))
    assert np.allclose(ev.t, [1e-3, 2.5e-3])
    ev = read_events(tmp_path / "us.txt", time_unit="s")
    assert np.array_equal(ev.t, [1000.0, 2500.0])


def test_h5_dsec_layout(tmp_path):
    with h5py.File(tmp_path / "dsec.h5", "w") as f:
        g = f.create_group("events")
        g["x"] = np.array([1, 2, 3], np.uint16)
        g["y"] = np.array([4, 5, 6], np.uint16)
        g["t"] = np.array([0, 10, 30], np.uint32)  # microseconds relative to t_offset
        g["p"] = np.array([1, 0, 1], np.uint8)
        f["t_offset"] = np.int64(5_000_000)
        f["ms_to_idx"] = np.array([0, 3], np.uint64)
    ev = read_events(tmp_path / "dsec.h5", 640, 480)
    assert np.allclose(ev.t, [5.0, 5.00001, 5.00003], atol=1e-12, rtol=0)
    assert np.array_equal(ev.p, [1, -1, 1]) and (ev.width, ev.height) == (640, 480)


def test_h5_dsec_epoch_offset_does_not_overflow(tmp_path):
    with h5py.File(tmp_path / "dsec.h5", "w") as f:
        f["events/x"], f["events/y"], f["events/p"] = np.array([1, 2], np.uint16), [0, 0], np.array([0, 1], np.uint8)
        f["events/t"] = np.array([7, 4_000_000_000], np.uint32)
        f["t_offset"] = np.int64(1_600_000_000_000_000)  # epoch microseconds
    ev = read_events(tmp_path / "dsec.h5")
    assert np.allclose(ev.t, [1_600_000_000.000007, 1_600_004_000.0], atol=1e-6, rtol=0)


def test_h5_root_columns_and_compound_dataset(tmp_path):
    with h5py.File(tmp_path / "root.h5", "w") as f:
        f["x"], f["y"], f["t"], f["p"] = [1, 2], [3, 4], [0.1, 0.2], [1, -1]
    assert np.array_equal(read_events(tmp_path / "root.h5").p, [1, -1])
    rec = np.zeros(3, dtype=[("x", "<u2"), ("y", "<u2"), ("p", "<i2"), ("t", "<i8")])
    rec["x"], rec["y"], rec["p"], rec["t"] = [5, 6, 7], [1, 2, 3], [0, 1, 1], [100, 2000, 3000]
    with h5py.File(tmp_path / "cd.h5", "w") as f:
        f["CD/events"] = rec  # Prophesee-style compound records, integer microseconds
    ev = read_events(tmp_path / "cd.h5")
    assert np.array_equal(ev.x, [5, 6, 7]) and np.allclose(ev.t, [1e-4, 2e-3, 3e-3])
    assert np.array_equal(ev.p, [-1, 1, 1])


def test_h5_rpg_e2vid_layout(tmp_path):
    with h5py.File(tmp_path / "rpg.h5", "w") as f:
        f["events/xs"] = np.array([1, 2], np.int16)
        f["events/ys"] = np.array([3, 4], np.int16)
        f["events/ts"] = np.array([0.25, 0.5])
        f["events/ps"] = np.array([True, False])
    ev = read_events(tmp_path / "rpg.h5")
    assert np.array_equal(ev.t, [0.25, 0.5]) and np.array_equal(ev.p, [1, -1])


def test_h5_time_unit_attribute_and_whole_number_floats(tmp_path):
    with h5py.File(tmp_path / "ms.h5", "w") as f:
        f["events/x"], f["events/y"], f["events/p"] = [0, 1], [0, 1], [-1, 1]
        f["events/t"] = np.array([2.0, 3.0])
        f["events/t"].attrs["t_unit"] = "ms"
    assert np.allclose(read_events(tmp_path / "ms.h5").t, [2e-3, 3e-3])
    with h5py.File(tmp_path / "fus.h5", "w") as f:  # float microseconds (whole numbers, long span)
        f["events/x"], f["events/y"], f["events/p"] = [0, 1], [0, 1], [0, 1]
        f["events/t"] = np.array([100.0, 250000.0])
    assert np.allclose(read_events(tmp_path / "fus.h5").t, [1e-4, 0.25])
    assert np.array_equal(read_events(tmp_path / "fus.h5", time_unit="s").t, [100.0, 250000.0])


def test_npz_arrays(tmp_path):
    np.savez(tmp_path / "e.npz", t=np.array([0.1, 0.2]), x=np.array([3, 4]), y=np.array([5, 6]),
             p=np.array([0, 1]))
    ev = read_events(tmp_path / "e.npz")
    assert np.array_equal(ev.t, [0.1, 0.2]) and np.array_equal(ev.p, [-1, 1]) and (ev.width, ev.height) == (5, 7)


def test_aedat4_missing_package_message(tmp_path, monkeypatch):
    (tmp_path / "x.aedat4").write_bytes(b"#!AER-DAT4.0\r\n")
    monkeypatch.setitem(sys.modules, "aedat", None)  # import aedat now raises ImportError
    with pytest.raises(DataError, match=r"pip install 'motiongs\[aedat\]'") as e:
        read_events(tmp_path / "x.aedat4")
    assert "x.aedat4" in str(e.value)


def test_aedat4_corrupt_file(tmp_path):
    pytest.importorskip("aedat")
    (tmp_path / "bad.aedat4").write_bytes(b"garbage, not aedat")
    with pytest.raises(DataError, match="not a readable AEDAT4") as e:
        read_events(tmp_path / "bad.aedat4")
    assert "bad.aedat4" in str(e.value)


# ---------------------------------------------------------------------------------------------------
# validation: every error names the file and the problem

@pytest.mark.parametrize("text, problem", [
    ("", "event file is empty"),
    ("# only a comment\n\n", "contains no events"),
    ("0.1 1 2 0\n0.2 1 2\n", "line 2: expected 4 values 't x y p', got 3"),
    ("0.1 1 2 0\n0.2 1 2 1\n0.3 1 x 1\n", "line 3: not a number: 'x'"),
    ("0.1 1 2 0 7\n", "line 1: expected 4 values 't x y p', got 5"),
    ("0.1 1 2 0\nnan 1 2 1\n", "event 1: t is NaN or infinite"),
    ("0.1 1 2 0\n0.2 1 inf 1\n", "event 1: y is NaN or infinite"),
    ("0.1 1 2 0\n0.2 1 2 2\n", "event 1: polarity 2"),
    ("0.1 1 2 -1\n0.2 1 2 0\n", "event 1: polarity 0"),
    ("0.1 1.5 2 0\n", "event 0: pixel coordinate x=1.5 is not an integer"),
    ("0.1 -1 2 0\n", "event 0: negative pixel coordinate x=-1"),
    ("0.1 1 2 0\n0.2 40 2 1\n", "event 1: x=40 outside the sensor (width 40)"),
    ("0.1 1 2 0\n0.2 1 30 1\n", "event 1: y=30 outside the sensor (height 30)"),
    ("0 0\n0.1 1 2 0\n", "line 1: sensor size 0x0 is not positive"),
])
def test_text_validation_errors(tmp_path, text, problem):
    path = _write_text(tmp_path / "bad.txt", text)
    with pytest.raises(DataError) as e:
        read_events(path, 40, 30)
    assert problem in str(e.value) and str(path) in str(e.value)
    assert e.value.path == path


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(DataError, match="event file not found") as e:
        read_events(tmp_path / "nope.h5")
    assert "nope.h5" in str(e.value)
    _write_text(tmp_path / "e.csv", "0.1 1 2 0\n")
    with pytest.raises(DataError, match="unknown event file type '.csv'"):
        read_events(tmp_path / "e.csv")
    _write_text(tmp_path / "fake.h5", "not hdf5")
    with pytest.raises(DataError, match="not a readable HDF5 file"):
        read_events(tmp_path / "fake.h5")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["images"] = np.zeros(3)
    with pytest.raises(DataError, match="no event arrays found"):
        read_events(tmp_path / "other.h5")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(DataError, match="no event arrays found"):
        read_events(tmp_path / "other.npz")
    with h5py.File(tmp_path / "unit.h5", "w") as f:
        f["events/x"], f["events/y"], f["events/t"], f["events/p"] = [0], [0], [0.0], [1]
        f["events"].attrs["t_unit"] = "fortnights"
    with pytest.raises(DataError, match="unknown time unit 'fortnights'"):
        read_events(tmp_path / "unit.h5")


def test_empty_containers(tmp_path):
    ev = EventStream.empty(8, 6)
    for suffix in (".h5", ".npz"):
        path = write_events(tmp_path / f"e{suffix}", ev)
        with pytest.raises(DataError, match="contains no events"):
            read_events(path)
        back = read_events(path, allow_empty=True)
        assert len(back) == 0 and (back.width, back.height) == (8, 6)


def test_h5_column_length_mismatch(tmp_path):
    with h5py.File(tmp_path / "len.h5", "w") as f:
        f["events/x"], f["events/y"], f["events/t"], f["events/p"] = [0, 1], [0, 1], [0.0], [1, 1]
    with pytest.raises(DataError, match="event columns differ in length"):
        read_events(tmp_path / "len.h5")


def test_unsorted_sorted_with_warning_or_refused(tmp_path):
    path = _write_text(tmp_path / "u.txt", "0.3 1 1 1\n0.1 2 2 0\n0.2 3 3 1\n")
    with pytest.warns(UserWarning, match=r"u.txt: 1 events out of time order \(first at event 1\); sorted"):
        ev = read_events(path)
    assert np.array_equal(ev.t, [0.1, 0.2, 0.3]) and np.array_equal(ev.x, [2, 3, 1])
    assert np.array_equal(ev.p, [-1, 1, 1])
    with pytest.raises(DataError, match="event 1: timestamps not sorted"):
        read_events(path, on_unsorted="error")


# ---------------------------------------------------------------------------------------------------
# the real recordings (../shared/data/README.md)

@pytest.mark.skipif(not ECD_EVENTS.is_file(), reason="shared data folder absent")
def test_real_ecd_text():
    ev = read_events(ECD_EVENTS, 240, 180)
    assert len(ev) == 34_634 and (ev.width, ev.height) == (240, 180)
    assert ev.t[0] == pytest.approx(0.0, abs=1e-9) and ev.t[-1] == pytest.approx(0.791017, abs=1e-6)
    assert round(100 * ev.on_fraction, 1) == 39.9
    assert np.all(np.diff(ev.t) >= 0)
    assert ev.x.max() < 240 and ev.y.max() < 180


@pytest.mark.skipif(not AEDAT4_FILE.is_file(), reason="shared data folder absent")
def test_real_aedat4():
    pytest.importorskip("aedat")
    ev = read_events(AEDAT4_FILE)
    assert len(ev) == 111_954 and (ev.width, ev.height) == (320, 240)
    assert round(ev.duration, 3) == 0.590
    assert round(100 * ev.on_fraction, 1) == 49.1
    assert ev.t[0] > 1e9  # absolute epoch seconds are kept
    assert np.all(np.diff(ev.t) >= 0)
