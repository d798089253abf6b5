"""TUM trajectory files: ``t tx ty tz qx qy qz qw`` per line, camera-to-world, quaternion w last."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motiongs.errors import DataError


@dataclass
class Trajectory:
    """Timestamped camera-to-world poses."""

    t: np.ndarray  # [T] float64 seconds, increasing
    c2w: np.ndarray  # [T, 4, 4] float64

    def __len__(self) -> int:
        return len(self.t)

    @property
    def positions(self) -> np.ndarray:  # [T, 3]
        return self.c2w[:, :3, 3]


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """[..., 4] wxyz (any norm) -> [..., 3, 3] rotation."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """[..., 3, 3] rotation -> [..., 4] unit wxyz with w >= 0 (Shepperd's method, stable for all R)."""
    R = np.asarray(R, dtype=np.float64)
    flat = R.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    for i, m in enumerate(flat):
        tr = np.trace(m)
        if tr > 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
        q = np.asarray(q)
        out[i] = q * (1.0 if q[0] >= 0 else -1.0) / np.linalg.norm(q)
    return out.reshape(R.shape[:-2] + (4,))


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM file; '#' comments and blank lines are skipped. Errors name the file and line."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "trajectory file not found")
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 8:
            raise DataError(path, f"line {lineno}: expected 8 numbers 't tx ty tz qx qy qz qw', got {len(parts)}")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            raise DataError(path, f"line {lineno}: not a number in {line!r}") from None
    if not rows:
        raise DataError(path, "trajectory file has no poses")
    a = np.asarray(rows, dtype=np.float64)
    if not np.isfinite(a).all():
        bad = int(np.argwhere(~np.isfinite(a).all(1))[0, 0])
        raise DataError(path, f"pose {bad} contains NaN or infinity")
    if np.any(np.diff(a[:, 0]) < 0):
        raise DataError(path, "timestamps are not sorted")
    qn = np.linalg.norm(a[:, 4:8], axis=1)
    if np.any(qn < 1e-6):
        raise DataError(path, f"pose {int(np.argmin(qn))} has a zero quaternion")
    c2w = np.tile(np.eye(4), (len(a), 1, 1))
    c2w[:, :3, :3] = quat_wxyz_to_matrix(a[:, [7, 4, 5, 6]])
    c2w[:, :3, 3] = a[:, 1:4]
    return Trajectory(t=a[:, 0].copy(), c2w=c2w)


def write_tum(path: str | Path, traj: Trajectory) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    q = matrix_to_quat_wxyz(traj.c2w[:, :3, :3])
    with path.open("w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw (camera-to-world)\n")
        for t, T, qq in zip(traj.t, traj.c2w, q):
            x, y, z = T[:3, 3]
            f.write(f"{t:.9f} {x:.9f} {y:.9f} {z:.9f} {qq[1]:.9f} {qq[2]:.9f} {qq[3]:.9f} {qq[0]:.9f}\n")
