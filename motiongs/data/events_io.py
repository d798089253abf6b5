"""Event files in and out: ECD text, HDF5 (native, DSEC, rpg/E2VID), npz, AEDAT4 (read only).

``read_events(path)`` dispatches on the suffix and returns a validated ``EventStream`` (polarity
{-1, +1} int8, t float64 seconds, x/y int32, sorted by time; see ``EventStream.from_arrays`` for the
checks and the unsorted-timestamp policy). ``write_events(path, events)`` writes .txt, .h5 or .npz.

Time units. ``time_unit="auto"`` (the default) decides in this order:
  1. a unit the file states: h5 attribute ``t_unit``/``units``/``unit`` on the t dataset or its
     group, npz array ``t_unit`` ("s", "ms", "us" or "ns");
  2. integer timestamps are microseconds (DSEC, AEDAT4, Prophesee), nanoseconds above 1e17
     (epoch-ns: as microseconds that would be the year 5000);
  3. float timestamps that are all whole numbers spanning >= 1000 units are microseconds too;
  4. anything else is seconds (ECD, rpg/E2VID, ESIM).
Pass ``time_unit="s"`` (or "ms", "us", "ns") to override. DSEC's ``t_offset`` (same unit as t) is
added. Absolute timestamps are kept (float64 keeps < 1 us resolution for epoch seconds).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import h5py
import numpy as np

from motiongs.errors import DataError
from motiongs.events.stream import EventStream

TIME_UNITS = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}  # ticks per second (divide: correctly rounded)
READ_SUFFIXES = (".txt", ".h5", ".hdf5", ".npz", ".aedat4")
WRITE_SUFFIXES = (".txt", ".h5", ".npz")
_COLUMN_NAMES = (("x", "y", "t", "p"), ("xs", "ys", "ts", "ps"))


def read_events(
    path: str | Path,
    width: int | None = None,
    height: int | None = None,
    *,
    time_unit: str = "auto",
    on_unsorted: str = "sort",
    allow_empty: bool = False,
) -> EventStream:
    """Read an event file (by suffix: .txt, .h5/.hdf5, .npz, .aedat4). ``width``/``height``, when
    given, bound the coordinates and must agree with a size the file states; otherwise the file's
    size, else (max + 1), is used. A file without events is an error unless ``allow_empty`` (then
    an h5/npz container with empty arrays reads as an empty stream; a 0-byte file stays an error)."""
    path = Path(path)
    if time_unit != "auto" and time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit must be 'auto' or one of {tuple(TIME_UNITS)}, got {time_unit!r}")
    if not path.is_file():
        raise DataError(path, "event file not found")
    if path.stat().st_size == 0:
        raise DataError(path, "event file is empty")
    suffix = path.suffix.lower()
    readers = {".txt": _read_text, ".h5": _read_h5, ".hdf5": _read_h5, ".npz": _read_npz,
               ".aedat4": _read_aedat4}
    if suffix not in readers:
        raise DataError(path, f"unknown event file type {suffix!r} (expected one of {READ_SUFFIXES})")
    x, y, t, p, size, declared_unit = readers[suffix](path)
    unit = time_unit if time_unit != "auto" else (declared_unit or _guess_time_unit(t))
    if unit not in TIME_UNITS:
        raise DataError(path, f"unknown time unit {unit!r} stated in the file (expected one of {tuple(TIME_UNITS)})")
    t = np.asarray(t, dtype=np.float64) / TIME_UNITS[unit]
    if size is not None:
        for name, given, stated in (("width", width, size[0]), ("height", height, size[1])):
            if given is not None and int(given) != int(stated):
                raise DataError(path, f"file states sensor {name} {stated}, expected {given}")
        width, height = size
    return EventStream.from_arrays(x, y, t, p, width, height, source=path, on_unsorted=on_unsorted,
                                   allow_empty=allow_empty)


def _guess_time_unit(t: np.ndarray) -> str:
    if len(t) == 0:
        return "s"
    if t.dtype.kind in "iu":
        return "ns" if float(np.abs(t).max()) > 1e17 else "us"
    tf = t[np.isfinite(t)]
    if len(tf) and np.all(tf == np.round(tf)) and float(tf.max() - tf.min()) >= 1000.0:
        return "ns" if float(np.abs(tf).max()) > 1e17 else "us"
    return "s"


# ---------------------------------------------------------------------------------------------------
# ECD text: "t x y p" per line; '#' comments and blank lines skipped; an optional first line
# "width height" (rpg/E2VID text convention) states the sensor size; commas may separate values.
# numpy's C loadtxt parses (~0.25 us per line here, 3x faster than np.fromstring plus a line
# check); only when it fails does a Python scan find the offending line for the message.

def _read_text(path: Path):
    header, skip, delimiter = _text_layout(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # loadtxt warns on input without data
            rows = np.loadtxt(path, dtype=np.float64, comments="#", delimiter=delimiter, skiprows=skip,
                              ndmin=2)
    except ValueError as e:
        _raise_first_bad_line(path, skip, delimiter)
        raise DataError(path, f"could not parse as 't x y p' lines ({e})") from None
    except UnicodeDecodeError:
        raise DataError(path, "not a text file") from None
    if rows.shape[0] == 0:
        raise DataError(path, "contains no events")
    if rows.shape[1] != 4:
        _raise_first_bad_line(path, skip, delimiter)
    return rows[:, 1], rows[:, 2], rows[:, 0], rows[:, 3], header, None


def _text_layout(path: Path) -> tuple[tuple[int, int] | None, int, str | None]:
    """(sensor size from a 'width height' first line, lines to skip, delimiter) from the first data line."""
    with path.open("rb") as f:
        for lineno, raw in enumerate(f, 1):
            line = raw.strip()
            if not line or line.startswith(b"#"):
                continue
            delimiter = "," if b"," in line else None
            tokens = line.replace(b",", b" ").split()
            if len(tokens) == 2 and all(tok.isdigit() for tok in tokens):
                size = (int(tokens[0]), int(tokens[1]))
                if min(size) <= 0:
                    raise DataError(path, f"line {lineno}: sensor size {size[0]}x{size[1]} is not positive")
                return size, lineno, delimiter
            return None, 0, delimiter
    raise DataError(path, "contains no events")


def _raise_first_bad_line(path: Path, skip: int, delimiter: str | None) -> None:
    with path.open("rb") as f:
        for lineno, raw in enumerate(f, 1):
            line = raw.strip()
            if lineno <= skip or not line or line.startswith(b"#"):
                continue
            tokens = line.replace(b",", b" ").split() if delimiter else line.split()
            if len(tokens) != 4:
                raise DataError(path, f"line {lineno}: expected 4 values 't x y p', got {len(tokens)}")
            for tok in tokens:
                try:
                    float(tok)
                except ValueError:
                    bad = tok.decode(errors="replace")
                    raise DataError(path, f"line {lineno}: not a number: {bad!r}") from None


# ---------------------------------------------------------------------------------------------------
# HDF5 and npz

def _read_h5(path: Path):
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DataError(path, f"not a readable HDF5 file ({e})") from None
    with f:
        found = _find_h5_columns(f)
        if found is None:
            raise DataError(path, "no event arrays found (expected events/{x,y,t,p}, events/{xs,ys,ts,ps} "
                                  "or a compound dataset 'events' with fields x, y, t, p)")
        holder, read = found
        try:
            x, y, t, p = read()
        except OSError as e:  # e.g. Prophesee's ECF codec: an HDF5 filter plugin not installed
            raise DataError(path, f"cannot decode the event arrays ({e})") from None
        unit = None
        for obj in (*holder, f):
            unit = next((_attr_str(obj.attrs[k]) for k in ("t_unit", "units", "unit") if k in obj.attrs), None)
            if unit is not None:
                break
        if "t_offset" in f:  # DSEC: t relative to t_offset, same unit
            t = _add_offset(t, f["t_offset"][()])
        size = _stated_size(path, {**dict(f.attrs), **{k: v for o in holder for k, v in o.attrs.items()}})
    return x, y, t, p, size, unit


def _find_h5_columns(f: h5py.File):
    """(objects whose attributes may state the unit/size, a reader of x, y, t, p) or None."""
    for group in (f.get("events"), f):
        if isinstance(group, h5py.Group):
            for cols in _COLUMN_NAMES:
                if all(c in group and isinstance(group[c], h5py.Dataset) for c in cols):
                    return (group[cols[2]], group), lambda g=group, c=cols: tuple(g[n][()] for n in c)
    for name in ("events", "CD/events"):
        ds = f.get(name)
        if isinstance(ds, h5py.Dataset) and ds.dtype.names and all(c in ds.dtype.names for c in "xytp"):
            return (ds,), lambda d=ds: _compound_columns(d[()])
    return None


def _compound_columns(a: np.ndarray) -> tuple[np.ndarray, ...]:
    return a["x"], a["y"], a["t"], a["p"]


def _add_offset(t: np.ndarray, offset) -> np.ndarray:
    """t + offset without overflowing narrow integer columns (DSEC keeps t as uint32 microseconds)."""
    if t.dtype.kind in "iu" and np.asarray(offset).dtype.kind in "iu":
        return t.astype(np.int64) + np.int64(offset)
    return t.astype(np.float64) + float(offset)


def _read_npz(path: Path):
    try:
        z = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as e:
        raise DataError(path, f"not a readable npz archive ({e})") from None
    with z:
        names = next((cols for cols in _COLUMN_NAMES if all(c in z.files for c in cols)), None)
        if names is None:
            raise DataError(path, f"no event arrays found (expected t, x, y, p; has {sorted(z.files)})")
        x, y, t, p = (z[c] for c in names)
        unit = _attr_str(z["t_unit"]) if "t_unit" in z.files else None
        if "t_offset" in z.files:
            t = _add_offset(t, z["t_offset"][()])
        size = _stated_size(path, {k: z[k] for k in ("width", "height") if k in z.files})
    return x, y, t, p, size, unit


def _attr_str(v) -> str:
    v = np.asarray(v).reshape(-1)[0] if np.ndim(v) else np.asarray(v).item()
    return (v.decode() if isinstance(v, bytes) else str(v)).strip().lower().replace("µs", "us")


def _stated_size(path: Path, attrs: dict) -> tuple[int, int] | None:
    if "width" not in attrs or "height" not in attrs:
        return None
    try:
        w, h = int(np.asarray(attrs["width"]).item()), int(np.asarray(attrs["height"]).item())
    except (TypeError, ValueError):
        raise DataError(path, f"width/height are not integers: {attrs['width']!r}, {attrs['height']!r}") from None
    if w <= 0 or h <= 0:
        raise DataError(path, f"stated sensor size {w}x{h} is not positive")
    return w, h


# ---------------------------------------------------------------------------------------------------
# AEDAT4 (iniVation DV), through the optional ``aedat`` package

def _read_aedat4(path: Path):
    try:
        import aedat
    except ImportError:
        raise DataError(path, "reading AEDAT4 needs the optional 'aedat' package: "
                              "pip install 'motiongs[aedat]' (or: pip install aedat)") from None
    try:
        decoder = aedat.Decoder(str(path))
        streams = decoder.id_to_stream()
        ids = sorted(i for i, s in streams.items() if s.get("type") == "events")
        if not ids:
            raise DataError(path, "contains no event stream")
        sid = ids[0]
        packets = [pk["events"] for pk in decoder if pk["stream_id"] == sid and "events" in pk]
    except DataError:
        raise
    except Exception as e:  # the decoder raises plain RuntimeError/OSError on corrupt files
        raise DataError(path, f"not a readable AEDAT4 file ({e})") from None
    if not packets or sum(len(pk) for pk in packets) == 0:
        raise DataError(path, "contains no events")
    ev = np.concatenate(packets)
    info = streams[sid]
    size = (int(info["width"]), int(info["height"])) if "width" in info and "height" in info else None
    return ev["x"], ev["y"], ev["t"], ev["on"], size, "us"


# ---------------------------------------------------------------------------------------------------
# writing

def write_events(path: str | Path, events: EventStream) -> Path:
    """Write ``events`` by suffix: .txt (ECD "t x y p", p in {0,1}, t with 9 decimals: ns
    quantisation, no size header so ECD tools read it), .h5 (events/{x,y,t,p}: uint16 x, y,
    uint8 p in {0,1}, float64 t seconds with attribute t_unit="s", width/height attributes) or .npz
    (same arrays plus width, height, t_unit). h5 and npz round-trip exactly."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in WRITE_SUFFIXES:
        raise DataError(path, f"cannot write events as {suffix!r} (expected one of {WRITE_SUFFIXES})")
    path.parent.mkdir(parents=True, exist_ok=True)
    p01 = (events.p > 0).astype(np.uint8)
    if suffix == ".txt":
        with path.open("w") as f:
            step = 1 << 16
            for i in range(0, len(events), step):
                s = slice(i, i + step)
                k = len(events.t[s])
                flat = [None] * (4 * k)  # interleaved columns for one C-level % per chunk: 3x faster
                flat[0::4], flat[1::4] = events.t[s].tolist(), events.x[s].tolist()
                flat[2::4], flat[3::4] = events.y[s].tolist(), p01[s].tolist()
                f.write(("%.9f %d %d %d\n" * k) % tuple(flat))
    elif suffix == ".h5":
        coord = np.uint16 if max(events.width, events.height) <= 65536 else np.int32
        with h5py.File(path, "w") as f:
            g = f.create_group("events")
            g.attrs["width"], g.attrs["height"] = events.width, events.height
            g.create_dataset("x", data=events.x.astype(coord))
            g.create_dataset("y", data=events.y.astype(coord))
            g.create_dataset("t", data=events.t.astype(np.float64)).attrs["t_unit"] = "s"
            g.create_dataset("p", data=p01)
    else:
        np.savez(path, x=events.x, y=events.y, t=events.t, p=p01, width=events.width,
                 height=events.height, t_unit=np.array("s"))
    return path
