"""Sequences on disk (DESIGN §5, ECD-compatible): ``read_sequence`` and ``SequenceWriter``.

```
<seq>/calib.txt        fx fy cx cy [k1 k2 p1 p2 k3]
<seq>/images.txt       t path                       one line per frame
<seq>/exposures.txt    t_start t_end                one line per frame, same order   (optional)
<seq>/events.h5|.npz|.txt|.aedat4                   any format of motiongs.data.events_io (optional)
<seq>/groundtruth.txt  TUM, camera-to-world         (optional)
<seq>/sharp.txt        t path   + sharp/            sharp images at mid-exposure     (optional)
<seq>/depth/<image stem>.npy|.png                   depth in metres at mid-exposure  (optional)
<seq>/meta.yaml        width, height, exposure_s, contrast_threshold, image_encoding, ...  (optional)
```
Exposure windows come from exposures.txt; without it from meta.yaml ``exposure_s`` centred on the
image timestamp; without either they are empty (t_start = t_end = t, a sharp frame).
``meta["exposure_source"]`` says which. Image size: meta.yaml width/height, else the first image.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from motiongs.data.events_io import read_events, write_events
from motiongs.data.images import BIT_DEPTHS, ENCODINGS, load_depth, load_image, save_depth, save_image
from motiongs.data.tum import Trajectory, read_tum, write_tum
from motiongs.data.types import Calibration, Frame, Sequence
from motiongs.errors import DataError
from motiongs.events.stream import EventStream

EVENT_FILES = ("events.h5", "events.hdf5", "events.npz", "events.txt", "events.aedat4")
WRITE_EVENT_FORMATS = ("h5", "txt", "npz")
_META_NUMBERS = {"exposure_s": (0.0, False), "contrast_threshold": (0.0, True), "depth_scale": (0.0, True)}


def _fmt_t(t: float) -> str:
    """Shortest decimal that reads back as the same float64 (no exponent: ECD tools parse it)."""
    return np.format_float_positional(float(t), unique=True, trim="0")


def _plain(v):
    """numpy scalars/arrays -> plain Python, so meta.yaml is readable by safe_load anywhere."""
    if isinstance(v, dict):
        return {str(k): _plain(w) for k, w in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(w) for w in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, Path):
        return str(v)
    return v


# ---------------------------------------------------------------------------------------------------
# writing

class SequenceWriter:
    """Write a sequence frame by frame (images go to disk at once; the text files at ``close``).

    Images (blurred and sharp) are PNGs of *linear* intensity, 8 or 16 bit (``bit_depth``); depth
    maps are float32 .npy in metres. Usable as a context manager (closes on success).
    """

    def __init__(self, root: str | Path, calib: Calibration, meta: dict, *, events_format: str = "h5",
                 bit_depth: int = 16):
        if events_format not in WRITE_EVENT_FORMATS:
            raise ValueError(f"events_format must be one of {WRITE_EVENT_FORMATS}, got {events_format!r}")
        if bit_depth not in BIT_DEPTHS:
            raise ValueError(f"bit_depth must be one of {BIT_DEPTHS}, got {bit_depth}")
        self.root = Path(root)
        self.calib = calib
        self.meta = dict(meta or {})
        self.events_format = events_format
        self.bit_depth = bit_depth
        self._frames: list[tuple[float, float, float, str, str | None]] = []  # t, t0, t1, image, sharp
        self._events: EventStream | None = None
        self._groundtruth: Trajectory | None = None
        self._closed = False
        self.root.mkdir(parents=True, exist_ok=True)

    def __enter__(self) -> SequenceWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()

    def _check_size(self, a: np.ndarray, what: str) -> None:
        if tuple(np.shape(a)[:2]) != (self.calib.height, self.calib.width):
            raise ValueError(f"{what} is {np.shape(a)[1]}x{np.shape(a)[0]}, the camera is "
                             f"{self.calib.width}x{self.calib.height}")

    def add_frame(self, t: float, t_start: float, t_end: float, image: np.ndarray, *,
                  sharp: np.ndarray | None = None, depth: np.ndarray | None = None) -> None:
        """image, sharp: float [H, W, 3] linear in [0, 1]; depth: float [H, W] metres (written as npy)."""
        if self._closed:
            raise RuntimeError("SequenceWriter is closed")
        t, t_start, t_end = float(t), float(t_start), float(t_end)
        if not np.isfinite([t, t_start, t_end]).all() or t_start > t_end:
            raise ValueError(f"bad frame times t={t}, exposure [{t_start}, {t_end}]")
        if self._frames and t <= self._frames[-1][0]:
            raise ValueError(f"frame times must increase: {t} after {self._frames[-1][0]}")
        name = f"frame_{len(self._frames):08d}"
        self._check_size(image, "image")
        image_rel = f"images/{name}.png"
        save_image(self.root / image_rel, image, bit_depth=self.bit_depth)
        sharp_rel = None
        if sharp is not None:
            self._check_size(sharp, "sharp image")
            sharp_rel = f"sharp/{name}.png"
            save_image(self.root / sharp_rel, sharp, bit_depth=self.bit_depth)
        if depth is not None:
            self._check_size(depth, "depth")
            save_depth(self.root / "depth" / f"{name}.npy", depth)
        self._frames.append((t, t_start, t_end, image_rel, sharp_rel))

    def set_events(self, events: EventStream) -> None:
        if (events.width, events.height) != (self.calib.width, self.calib.height):
            raise ValueError(f"events are {events.width}x{events.height}, the camera is "
                             f"{self.calib.width}x{self.calib.height}")
        self._events = events

    def set_groundtruth(self, traj: Trajectory) -> None:
        """Camera-to-world poses, written as TUM groundtruth.txt."""
        self._groundtruth = traj

    def close(self) -> Path:
        if self._closed:
            return self.root
        if not self._frames:
            raise ValueError("a sequence needs at least one frame")
        c, root = self.calib, self.root
        dist = np.zeros(5) if c.dist is None else np.asarray(c.dist, dtype=np.float64).reshape(-1)
        calib_values = [c.fx, c.fy, c.cx, c.cy, *dist.tolist()]
        (root / "calib.txt").write_text(" ".join(repr(float(v)) for v in calib_values) + "\n")
        (root / "images.txt").write_text("".join(f"{_fmt_t(t)} {img}\n" for t, _, _, img, _ in self._frames))
        (root / "exposures.txt").write_text("".join(f"{_fmt_t(a)} {_fmt_t(b)}\n" for _, a, b, _, _ in self._frames))
        if any(f[4] for f in self._frames):
            (root / "sharp.txt").write_text(
                "".join(f"{_fmt_t(0.5 * (a + b))} {s}\n" for _, a, b, _, s in self._frames if s))
        meta = {**_plain(self.meta), "width": c.width, "height": c.height, "image_encoding": "linear",
                "bit_depth": self.bit_depth}
        if self._events is not None:
            if len(self._events) == 0 and self.events_format == "txt":
                raise ValueError("an empty event stream needs events_format 'h5' or 'npz' (text has no size)")
            meta["events"] = write_events(root / f"events.{self.events_format}", self._events).name
            meta["n_events"] = len(self._events)
        if self._groundtruth is not None:
            write_tum(root / "groundtruth.txt", self._groundtruth)
        if (root / "depth").is_dir():
            meta["depth_format"] = "npy float32 metres"
        (root / "meta.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        self._closed = True
        return root


# ---------------------------------------------------------------------------------------------------
# reading

def _lines(path: Path, what: str) -> list[tuple[int, str]]:
    """Non-blank, non-comment lines as (line number, stripped text); none at all is an error."""
    if not path.is_file():
        raise DataError(path, "file not found")
    lines = path.read_text(errors="replace").splitlines()
    out = [(i, ln.strip()) for i, ln in enumerate(lines, 1) if ln.strip() and not ln.strip().startswith("#")]
    if not out:
        raise DataError(path, f"file is empty (expected {what})")
    return out


def _rows(path: Path, ncols: tuple[int, ...], what: str) -> list[tuple[int, list[str]]]:
    """Lines of numbers as (line number, tokens), each with a column count in ``ncols``."""
    out = []
    for lineno, line in _lines(path, what):
        tokens = line.replace(",", " ").split()
        if len(tokens) not in ncols:
            raise DataError(path, f"line {lineno}: expected {what}, got {len(tokens)} values")
        out.append((lineno, tokens))
    return out


def _number(path: Path, lineno: int, tok: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise DataError(path, f"line {lineno}: not a number: {tok!r}") from None
    if not np.isfinite(v):
        raise DataError(path, f"line {lineno}: {tok!r} is not finite")
    return v


def _timed_paths(root: Path, name: str) -> list[tuple[float, Path]]:
    """images.txt / sharp.txt: 't path' lines, times increasing, every file present."""
    path = root / name
    out = []
    for lineno, line in _lines(path, "'t path'"):
        parts = line.split(None, 1)  # the path may contain spaces
        if len(parts) != 2:
            raise DataError(path, f"line {lineno}: expected 't path', got {len(parts)} values")
        tok_t, tok_p = parts
        t = _number(path, lineno, tok_t)
        if out and t <= out[-1][0]:
            raise DataError(path, f"line {lineno}: timestamp {tok_t} does not increase")
        img = root / tok_p
        if not img.is_file():
            raise DataError(path, f"line {lineno}: image {tok_p} not found")
        out.append((t, img))
    return out


def _read_meta(root: Path) -> dict:
    path = root / "meta.yaml"
    if not path.is_file():
        return {}
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise DataError(path, f"not valid YAML ({str(e).splitlines()[0]})") from None
    meta = {} if meta is None else meta
    if not isinstance(meta, dict):
        raise DataError(path, "must be a mapping of keys to values")
    for key in ("width", "height", "bit_depth", "n_events"):
        v, low = meta.get(key), 0 if key == "n_events" else 1
        if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < low):
            raise DataError(path, f"{key} must be a {'non-negative' if low == 0 else 'positive'} integer, got {v!r}")
    for key, (low, strict) in _META_NUMBERS.items():
        v = meta.get(key)
        if v is None:
            continue
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
        if not ok or v < low or (strict and v == low):
            raise DataError(path, f"{key} must be a {'positive' if strict else 'non-negative'} number, got {v!r}")
    if meta.get("image_encoding", "linear") not in ENCODINGS:
        raise DataError(path, f"image_encoding must be one of {ENCODINGS}, got {meta['image_encoding']!r}")
    return meta


def _read_calib(root: Path, width: int, height: int) -> Calibration:
    path = root / "calib.txt"
    rows = _rows(path, (4, 5, 6, 7, 8, 9), "'fx fy cx cy [k1 k2 p1 p2 k3]'")
    if len(rows) != 1:
        raise DataError(path, f"line {rows[1][0]}: expected one line of intrinsics, found {len(rows)}")
    lineno, tokens = rows[0]
    v = [_number(path, lineno, tok) for tok in tokens]
    if v[0] <= 0 or v[1] <= 0:
        raise DataError(path, f"focal lengths must be positive, got fx={v[0]}, fy={v[1]}")
    dist = np.zeros(5)
    dist[: len(v) - 4] = v[4:]
    return Calibration(fx=v[0], fy=v[1], cx=v[2], cy=v[3], width=width, height=height, dist=dist)


def _exposures(root: Path, times: list[float], meta: dict) -> tuple[list[tuple[float, float]], str]:
    path = root / "exposures.txt"
    if path.is_file():
        rows = _rows(path, (2,), "'t_start t_end'")
        if len(rows) != len(times):
            raise DataError(path, f"has {len(rows)} exposures for {len(times)} frames in images.txt")
        out = []
        for lineno, (a, b) in rows:
            t0, t1 = _number(path, lineno, a), _number(path, lineno, b)
            if t1 < t0:
                raise DataError(path, f"line {lineno}: exposure ends ({b}) before it starts ({a})")
            out.append((t0, t1))
        return out, "exposures.txt"
    if meta.get("exposure_s") is not None:
        half = 0.5 * float(meta["exposure_s"])
        return [(t - half, t + half) for t in times], "meta.yaml exposure_s"
    return [(t, t) for t in times], "none (zero exposure)"


def _match_sharp(root: Path, frames: list[Frame]) -> None:
    """sharp.txt: one line per frame (by order), or fewer lines matched to a frame by timestamp
    (mid-exposure or image time, within 1 us)."""
    path = root / "sharp.txt"
    if not path.is_file():
        return
    sharp = _timed_paths(root, "sharp.txt")
    if len(sharp) == len(frames):
        for f, (_, p) in zip(frames, sharp):
            f.sharp_path = p
        return
    t_mid = np.array([f.t_mid for f in frames])
    t_img = np.array([f.t for f in frames])
    for t, p in sharp:
        err = np.minimum(np.abs(t_mid - t), np.abs(t_img - t))
        i = int(np.argmin(err))
        if err[i] > 1e-6:
            raise DataError(path, f"sharp image {p.name} at t={_fmt_t(t)} matches no frame's time")
        frames[i].sharp_path = p


def find_events_file(root: str | Path, meta: dict | None = None) -> Path | None:
    """The events file of a sequence folder: meta.yaml ``events`` if given, else the first of
    events.h5, .hdf5, .npz, .txt, .aedat4 present."""
    root = Path(root)
    if meta and meta.get("events"):
        path = root / str(meta["events"])
        if not path.is_file():
            raise DataError(root / "meta.yaml", f"events file {meta['events']} not found")
        return path
    return next((root / n for n in EVENT_FILES if (root / n).is_file()), None)


def read_sequence(root: str | Path, *, load_events: bool = True) -> Sequence:
    """Open a sequence folder (DESIGN §5). An Event Camera Dataset sequence opens as it is."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(root, "sequence folder not found")
    meta = _read_meta(root)
    images = _timed_paths(root, "images.txt")
    first = load_image(images[0][1])
    h, w = first.shape[:2]
    if (meta.get("width", w), meta.get("height", h)) != (w, h):
        raise DataError(images[0][1], f"image is {w}x{h}, meta.yaml says {meta['width']}x{meta['height']}")
    calib = _read_calib(root, w, h)
    times = [t for t, _ in images]
    exposures, source = _exposures(root, times, meta)
    meta["exposure_source"] = source
    frames = [Frame(index=i, t=t, t_start=a, t_end=b, image_path=p)
              for i, ((t, p), (a, b)) in enumerate(zip(images, exposures))]
    _match_sharp(root, frames)
    depth_dir = root / "depth"
    if depth_dir.is_dir():
        for f in frames:
            f.depth_path = next((q for q in (depth_dir / (f.image_path.stem + s) for s in (".npy", ".png"))
                                 if q.is_file()), None)
    events_path = find_events_file(root, meta)
    events = None
    if load_events and events_path is not None:
        events = read_events(events_path, w, h, allow_empty=meta.get("n_events") == 0)
        if meta.get("n_events", len(events)) != len(events):
            raise DataError(events_path, f"has {len(events)} events, meta.yaml says {meta['n_events']}")
    gt_path = root / "groundtruth.txt"
    groundtruth = read_tum(gt_path) if gt_path.is_file() else None
    return Sequence(root=root, calib=calib, frames=frames, events=events, groundtruth=groundtruth,
                    meta=meta, events_path=events_path)


def load_frame_image(seq: Sequence, frame: Frame) -> np.ndarray:  # [H, W, 3] float32 linear
    return load_image(frame.image_path, encoding=seq.meta.get("image_encoding", "linear"))


def load_sharp_image(seq: Sequence, frame: Frame) -> np.ndarray | None:  # [H, W, 3] float32 linear
    if frame.sharp_path is None:
        return None
    return load_image(frame.sharp_path, encoding=seq.meta.get("image_encoding", "linear"))


def load_frame_depth(seq: Sequence, frame: Frame) -> np.ndarray | None:  # [H, W] float32 metres
    if frame.depth_path is None:
        return None
    return load_depth(frame.depth_path, depth_scale=float(seq.meta.get("depth_scale", 1000.0)))
