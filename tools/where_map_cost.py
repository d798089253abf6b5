"""Where in the image does one map lose to another? Two folders of scored frames as `tools/map_at_truth.py
--out` writes them (frame_<i>.npz: render and gt [H, W, 3] linear, the same true poses in both), A the
reference (say A1) and B the variant (say A2): the squared-error difference B - A, pooled over the
frames both hold, is split by what the ground truth looks like there — edge strength (the gt's luma
gradient) and brightness, in quartiles of the pixels — by image frequency (the error's low-pass at
`--sigma` px and the rest), by the image border, and, with `--sequence`, by how many events the pixel
fired in the frame's exposure and by the detail the sensor sees finer than the working resolution (the
RMS, over each working pixel's block, of the sensor-resolution log luminance's high-pass at one working
pixel). Each map's detail gain (the least-squares slope of its high-pass on the gt's: 1 = right
contrast of detail, < 1 blurred, > 1 over-sharpened) and mean colour offset say what kind of error it is.

    python tools/map_at_truth.py SEQ --config ablation/a1.yaml --out /tmp/a1 ...   # and a2 -> /tmp/a2
    python tools/where_map_cost.py /tmp/a1 /tmp/a2 --sequence SEQ --png /tmp/where

docs/results-log.md section 1 (fourteenth session) reports it.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path

import cv2
import numpy as np

from motiongs.data.images import save_image
from motiongs.data.sequence import load_sharp_image, read_sequence
from motiongs.errors import DataError, MotionGSError
from motiongs.events import loss
from motiongs.slam.config import EventConfig

LUMA = np.array(loss.LUMA)  # the luminance L_LI reads
QUARTILES = (0.25, 0.5, 0.75)
LOG_EPS = EventConfig().log_eps  # L = log(eps + Y), as L_LI's default (and the simulator's)
EVENT_BINS = (0, 1, 3, 6)  # lower ends: 0, 1-2, 3-5, 6+ events in the exposure


def read_frames(folder: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """{frame index: (render, gt)} [H, W, 3] float64 of a map_at_truth --out folder."""
    if not folder.is_dir():
        raise DataError(folder, "no such folder (write it with tools/map_at_truth.py --out)")
    frames = {}
    for path in sorted(folder.glob("frame_*.npz")):
        try:
            with np.load(path) as z:
                render, gt = z["render"].astype(np.float64), z["gt"].astype(np.float64)
            index = int(path.stem.split("_")[1])
        except (KeyError, ValueError, OSError, zipfile.BadZipFile) as e:
            raise DataError(path, f"not a map_at_truth frame (render, gt): {e}") from None
        if render.shape != gt.shape or render.ndim != 3 or render.shape[2] != 3:
            raise DataError(path, f"render {render.shape} and gt {gt.shape} must both be [H, W, 3]")
        frames[index] = (np.clip(render, 0.0, 1.0), gt)
    if not frames:
        raise DataError(folder, "holds no frame_<i>.npz")
    return frames


def high_pass(img: np.ndarray, sigma: float) -> np.ndarray:  # [H, W, (C)] -> same, the detail above sigma
    return img - cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


def edge_strength(gt: np.ndarray) -> np.ndarray:  # [H, W, 3] -> [H, W], |grad| of the luma
    y = gt @ LUMA
    gx = cv2.Sobel(y, cv2.CV_64F, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(y, cv2.CV_64F, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
    return np.hypot(gx, gy)


def scale_of(seq, shape: tuple[int, int], index: int) -> int:
    """The downscale s of scored frame ``index`` of ``shape`` (H, W) from the sequence's frames (as
    SLAM.image: //); the frame must be one of the sequence's."""
    if not 0 <= index < len(seq.frames):
        raise DataError(seq.root, f"has no frame {index} (0..{len(seq.frames) - 1}): not the scored maps' sequence?")
    h, w = shape
    s = seq.calib.width // w if w > 0 else 0
    if s < 1 or seq.calib.width // s != w or seq.calib.height // s != h:
        raise DataError(seq.root, f"its {seq.calib.width}x{seq.calib.height} frames do not reduce to the "
                                  f"scored frames' {w}x{h}")
    return s


def sensor_detail(seq, index: int, shape: tuple[int, int]) -> np.ndarray:
    """[H, W] the detail finer than one working pixel that the sensor's pixels see (module docstring), in
    log luminance as the events see it."""
    h, w = shape
    s = scale_of(seq, shape, index)
    sharp = load_sharp_image(seq, seq.frames[index])
    if sharp is None:
        raise DataError(seq.root, f"frame {index} has no sharp image")
    log_y = np.log(LOG_EPS + sharp.astype(np.float64) @ LUMA)[: h * s, : w * s]
    fine = log_y - cv2.GaussianBlur(log_y, (0, 0), float(s), borderType=cv2.BORDER_REFLECT)
    return np.sqrt((fine.reshape(h, s, w, s) ** 2).mean(axis=(1, 3)))


def event_counts(seq, index: int, shape: tuple[int, int]) -> np.ndarray:
    """[H, W] events each working pixel fired in frame ``index``'s exposure (the stream downscaled as the
    SLAM downscales it: one source pixel per block)."""
    h, w = shape
    if seq.events is None:
        raise DataError(seq.root, "has no events")
    s = scale_of(seq, shape, index)
    f = seq.frames[index]
    ev = seq.events.slice(f.t_start, f.t_end).downscaled(s, w, h)
    counts = np.zeros(h * w, dtype=np.int64)
    np.add.at(counts, ev.y.astype(np.int64) * w + ev.x, 1)
    return counts.reshape(h, w)


def split(delta: np.ndarray, e_a: np.ndarray, e_b: np.ndarray, labels: np.ndarray, names: list[str]) -> list[dict]:
    """Per label: share of pixels, each map's MSE there, and the share of the total MSE difference."""
    total = delta.sum()
    rows = []
    for k, name in enumerate(names):
        m = labels == k
        n = int(m.sum())
        rows.append({"bin": name, "pixels": n / labels.size,
                     "mse_a": float(e_a[m].mean()) if n else float("nan"),
                     "mse_b": float(e_b[m].mean()) if n else float("nan"),
                     "share": float(delta[m].sum() / total) if total != 0 else float("nan")})
    return rows


def quartile_labels(values: np.ndarray) -> tuple[np.ndarray, list[str]]:
    cuts = np.quantile(values, QUARTILES)
    names = [f"q{k + 1} ({lo:.3g}-{hi:.3g})" for k, (lo, hi) in
             enumerate(zip((values.min(), *cuts), (*cuts, values.max())))]
    return np.searchsorted(cuts, values, side="right"), names


def where_map_cost(a: dict, b: dict, *, sigma: float = 2.0, border: int = 8, seq=None) -> dict:
    """The split of the module docstring for frame dicts ``a``, ``b`` (read_frames), on their common frames."""
    common = sorted(set(a) & set(b))
    if not common:
        raise MotionGSError(f"the two folders share no frame (A: {sorted(a)}, B: {sorted(b)})")
    pix = {k: [] for k in ("e_a", "e_b", "edge", "luma", "border", "events", "sensor_detail")}
    freq = {"low_a": 0.0, "low_b": 0.0, "high_a": 0.0, "high_b": 0.0}
    gain, offset = {"a": [], "b": []}, {"a": [], "b": []}
    for i in common:
        (ra, gt), (rb, gt_b) = a[i], b[i]
        if gt.shape != gt_b.shape or not np.allclose(gt, gt_b):
            raise MotionGSError(f"frame {i}: the two folders' ground truths differ (not the same sequence/size)")
        h, w = gt.shape[:2]
        hp_gt = high_pass(gt, sigma)
        for key, r in (("a", ra), ("b", rb)):
            err = r - gt
            hp_err = high_pass(err, sigma)
            freq[f"high_{key}"] += float((hp_err ** 2).sum())
            freq[f"low_{key}"] += float(((err - hp_err) ** 2).sum())
            den = float((hp_gt * hp_gt).sum())  # 0: a gt without detail, no gain to fit
            gain[key].append(float((high_pass(r, sigma) * hp_gt).sum()) / den if den > 0 else float("nan"))
            offset[key].append(err.reshape(-1, 3).mean(axis=0))
            pix[f"e_{key}"].append((err ** 2).mean(axis=2).ravel())
        pix["edge"].append(edge_strength(gt).ravel())
        pix["luma"].append((gt @ LUMA).ravel())
        yy, xx = np.mgrid[:h, :w]
        pix["border"].append(((np.minimum(yy, h - 1 - yy) < border) | (np.minimum(xx, w - 1 - xx) < border)).ravel())
        if seq is not None:
            pix["events"].append(event_counts(seq, i, (h, w)).ravel())
            pix["sensor_detail"].append(sensor_detail(seq, i, (h, w)).ravel())
    cat = {k: np.concatenate(v) for k, v in pix.items() if v}
    e_a, e_b = cat["e_a"], cat["e_b"]
    delta = e_b - e_a
    psnr = lambda mse: float(10.0 * np.log10(1.0 / mse)) if mse > 0 else float("inf")
    result = {"frames": common, "psnr_a": psnr(e_a.mean()), "psnr_b": psnr(e_b.mean()),
              "splits": {}, "detail_gain": {k: float(np.mean(v)) for k, v in gain.items()},
              "offset": {k: np.mean(v, axis=0).tolist() for k, v in offset.items()}}
    n_pix = e_a.size * 3
    d_low, d_high = freq["low_b"] - freq["low_a"], freq["high_b"] - freq["high_a"]
    result["frequency"] = {"low_mse_a": freq["low_a"] / n_pix, "low_mse_b": freq["low_b"] / n_pix,
                           "high_mse_a": freq["high_a"] / n_pix, "high_mse_b": freq["high_b"] / n_pix,
                           "low_share": d_low / (d_low + d_high) if d_low + d_high != 0 else float("nan")}
    for key in ("edge", "luma", "sensor_detail"):
        if key not in cat:
            continue
        labels, names = quartile_labels(cat[key])
        result["splits"][key] = split(delta, e_a, e_b, labels, names)
    result["splits"]["border"] = split(delta, e_a, e_b, cat["border"].astype(int),
                                       ["interior", f"border ({border} px)"])
    if "events" in cat:
        labels = np.searchsorted(np.array(EVENT_BINS[1:]), cat["events"], side="right")
        names = [f"{lo}" if hi == lo + 1 else f"{lo}-{hi - 1}" for lo, hi in zip(EVENT_BINS, EVENT_BINS[1:])]
        result["splits"]["events"] = split(delta, e_a, e_b, labels, [*names, f"{EVENT_BINS[-1]}+"])
    return result


def write_panels(a: dict, b: dict, folder: Path) -> list[Path]:
    """FOLDER/where_<i>.png per common frame: gt | A | B (display gamma 2.2) | where B's squared error
    exceeds A's (red) or falls below it (blue), scaled to the frame's largest difference."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in sorted(set(a) & set(b)):
        (ra, gt), (rb, _) = a[i], b[i]
        d = ((rb - gt) ** 2).mean(axis=2) - ((ra - gt) ** 2).mean(axis=2)
        d = d / max(float(np.abs(d).max()), 1e-12)
        heat = np.stack([np.clip(d, 0, 1), np.zeros_like(d), np.clip(-d, 0, 1)], axis=-1)
        path = folder / f"where_{i:04d}.png"
        shown = [np.clip(x, 0.0, 1.0) ** (1.0 / 2.2) for x in (gt, ra, rb)]
        save_image(path, np.concatenate([*shown, heat], axis=1), bit_depth=8)
        paths.append(path)
    return paths


def report(r: dict, name_a: str, name_b: str) -> str:
    lines = [f"frames {r['frames']}, PSNR of the pooled MSE: A ({name_a}) {r['psnr_a']:.2f} dB, "
             f"B ({name_b}) {r['psnr_b']:.2f} dB",
             f"detail gain (1 = the gt's contrast of detail): A {r['detail_gain']['a']:.3f}, "
             f"B {r['detail_gain']['b']:.3f}",
             "mean offset render - gt (RGB): A " + " ".join(f"{v:+.4f}" for v in r["offset"]["a"])
             + ", B " + " ".join(f"{v:+.4f}" for v in r["offset"]["b"])]
    fq = r["frequency"]
    lines.append(f"frequency: low-pass MSE A {fq['low_mse_a']:.2e} B {fq['low_mse_b']:.2e}; high-pass A "
                 f"{fq['high_mse_a']:.2e} B {fq['high_mse_b']:.2e}; share of B - A in the low pass "
                 f"{fq['low_share']:.2f}")
    for key, rows in r["splits"].items():
        lines.append(f"\nby {key}: | bin | pixels | MSE A | MSE B | share of B - A |")
        for row in rows:
            lines.append(f"| {row['bin']} | {row['pixels']:.2f} | {row['mse_a']:.2e} | {row['mse_b']:.2e} | "
                         f"{row['share']:+.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", type=Path, help="the reference map's folder (map_at_truth --out)")
    p.add_argument("b", type=Path, help="the variant map's folder")
    p.add_argument("--sequence", type=Path, default=None, help="the sequence, to split by events per pixel")
    p.add_argument("--sigma", type=float, default=2.0, help="low-pass scale in working pixels")
    p.add_argument("--border", type=int, default=8, help="width of the border band in working pixels")
    p.add_argument("--png", type=Path, default=None, help="folder for gt | A | B | difference panels")
    args = p.parse_args(argv)
    try:
        seq = read_sequence(args.sequence) if args.sequence is not None else None
        a, b = read_frames(args.a), read_frames(args.b)
        result = where_map_cost(a, b, sigma=args.sigma, border=args.border, seq=seq)
    except MotionGSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(report(result, args.a.name, args.b.name))
    if args.png is not None:
        print("wrote " + ", ".join(str(p) for p in write_panels(a, b, args.png)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
