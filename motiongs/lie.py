"""SO(3) / SE(3) exponential and logarithm, geodesic interpolation and a 6-vector pose delta (torch).

Batched over any leading dimensions, differentiable, float32 and float64. Near zero rotation every
coefficient switches to its Taylor series (no 0/0, finite gradients at exactly zero); near pi the
logarithm reads the axis from the symmetric part of R, where the antisymmetric part vanishes.

Twist order: ``xi = (rho, omega)`` -- translation part first, then rotation (axis times angle), so
``se3_exp(xi)`` = [[Exp(omega), J(omega) rho], [0, 1]] with J the left Jacobian of SO(3).

Poses are 4x4 rigid transforms. The tracker stores world-to-camera "viewmats"; the geodesic
T(t) = T0 Exp(t Log(T0^-1 T1)) traces the same path whichever convention is used (inverting both
endpoints maps the camera-to-world geodesic onto the world-to-camera one), so nothing here depends on it.
"""

from __future__ import annotations

import math

import torch

# Below this squared angle the closed forms are replaced by their Taylor series. With 7 terms the
# truncation error at theta = 0.5 is < 1e-16 relative, and above it the closed forms (written without
# cancelling differences where possible) lose at most a few float32 ulps.
_SMALL_THETA2 = 0.25
# The log reads sin(theta) from the antisymmetric part; below this sin^2 it uses arcsin(s)/s as a series.
_SMALL_SIN2 = 0.01
# Below this cos(theta) (theta > 2 pi / 3) the log takes its axis from the symmetric part of R.
_NEAR_PI_COS = -0.5


def _series(x: torch.Tensor, coeffs: list[float]) -> torch.Tensor:
    """sum_k coeffs[k] x^k by Horner's rule."""
    out = torch.full_like(x, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        out = out * x + c
    return out


# Taylor coefficients in theta^2 (k = 0..6), each function even in theta:
_A = [(-1) ** k / math.factorial(2 * k + 1) for k in range(7)]  # sin(t)/t
_B = [(-1) ** k / math.factorial(2 * k + 2) for k in range(7)]  # (1 - cos t)/t^2
_C = [(-1) ** k / math.factorial(2 * k + 3) for k in range(7)]  # (t - sin t)/t^3
_E = [(-1) ** (k + 1) * 2 * k / math.factorial(2 * k + 2) for k in range(1, 8)]  # (2B - A)/t^2
# arcsin(s)/s in s^2 (theta/sin(theta) for theta < pi/2), 9 terms: error < 1e-17 for s^2 < 0.01
_ASIN = [math.factorial(2 * k) / (4**k * math.factorial(k) ** 2 * (2 * k + 1)) for k in range(9)]


def _coefficients(theta2: torch.Tensor, need: str) -> dict[str, torch.Tensor]:
    """A, B, C, D of the Rodrigues-type formulas for theta^2 [...], stable and differentiable at 0.

    A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3, D = (1 - A / (2B)) / t^2.
    """
    small = theta2 < _SMALL_THETA2
    # The closed-form branch must not see theta = 0, or torch.where back-propagates 0 * nan = nan.
    t2 = torch.where(small, torch.ones_like(theta2), theta2)
    t = t2.sqrt()
    half_sinc = torch.sin(0.5 * t) / (0.5 * t)
    out = {}
    A_closed = torch.sin(t) / t
    B_closed = 0.5 * half_sinc * half_sinc  # = (1 - cos t)/t^2 without the cancelling difference
    if "A" in need:
        out["A"] = torch.where(small, _series(theta2, _A), A_closed)
    if "B" in need:
        out["B"] = torch.where(small, _series(theta2, _B), B_closed)
    if "C" in need:
        out["C"] = torch.where(small, _series(theta2, _C), (t - torch.sin(t)) / (t2 * t))
    if "D" in need:
        B = torch.where(small, _series(theta2, _B), B_closed)
        D_closed = (1.0 - A_closed / (2.0 * B_closed)) / t2
        out["D"] = torch.where(small, _series(theta2, _E) / (2.0 * B), D_closed)
    return out


def hat(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] -> [..., 3, 3] skew-symmetric matrix with hat(a) b = a x b."""
    x, y, z = omega.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([
        torch.stack([zero, -z, y], -1),
        torch.stack([z, zero, -x], -1),
        torch.stack([-y, x, zero], -1),
    ], -2)


def vee(W: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] -> [..., 3]; the inverse of hat on skew matrices (reads the antisymmetric part)."""
    return 0.5 * torch.stack([
        W[..., 2, 1] - W[..., 1, 2],
        W[..., 0, 2] - W[..., 2, 0],
        W[..., 1, 0] - W[..., 0, 1],
    ], -1)


def _eye(like: torch.Tensor, n: int = 3) -> torch.Tensor:
    return torch.eye(n, dtype=like.dtype, device=like.device)


def so3_exp(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] axis-angle -> [..., 3, 3] rotation (Rodrigues)."""
    c = _coefficients((omega * omega).sum(-1), "AB")
    W = hat(omega)
    return _eye(omega) + c["A"][..., None, None] * W + c["B"][..., None, None] * (W @ W)


def so3_left_jacobian(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] -> [..., 3, 3] left Jacobian J = I + B W + C W^2 (the V of the SE(3) exponential)."""
    c = _coefficients((omega * omega).sum(-1), "BC")
    W = hat(omega)
    return _eye(omega) + c["B"][..., None, None] * W + c["C"][..., None, None] * (W @ W)


def so3_left_jacobian_inv(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] -> [..., 3, 3] inverse left Jacobian I - W / 2 + D W^2 (valid for |omega| < 2 pi)."""
    c = _coefficients((omega * omega).sum(-1), "D")
    W = hat(omega)
    return _eye(omega) - 0.5 * W + c["D"][..., None, None] * (W @ W)


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] rotation -> [..., 3] axis-angle with angle in [0, pi]."""
    v = vee(R)  # = sin(theta) n
    cos = 0.5 * (R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0)  # not clamped: atan2 needs no clamp
    sin2 = (v * v).sum(-1)

    # Small angle: omega = (theta / sin theta) v with theta/sin theta = arcsin(s)/s as a series in s^2.
    small = (sin2 < _SMALL_SIN2) & (cos > 0)
    omega_small = _series(sin2, _ASIN)[..., None] * v

    # Regular: theta = atan2(sin, cos), omega = (theta / sin) v.
    sin = torch.where(small, torch.ones_like(sin2), sin2).sqrt()
    safe_sin = torch.where(sin > 0, sin, torch.ones_like(sin))
    omega_reg = (torch.atan2(sin, cos) / safe_sin)[..., None] * v

    # Near pi: (R + R^T)/2 - cos I = (1 - cos) n n^T; take the column with the largest diagonal entry,
    # normalise it, orient it along v (sin theta >= 0), then theta = atan2(n . v, cos).
    S = 0.5 * (R + R.transpose(-1, -2)) - cos[..., None, None] * _eye(R)
    j = S.diagonal(dim1=-2, dim2=-1).argmax(-1)  # [...]
    col = torch.take_along_dim(S, j[..., None, None].expand(*j.shape, 3, 1), dim=-1)[..., 0]
    near_pi = cos < _NEAR_PI_COS
    # |col| >= (1 - cos) / sqrt(3) > 0.8 in this branch; elsewhere keep sqrt away from 0 (nan gradients)
    col_norm2 = (col * col).sum(-1)
    n = col / torch.where(near_pi, col_norm2, torch.ones_like(col_norm2)).sqrt()[..., None]
    sign = torch.where((n * v).sum(-1) < 0, -torch.ones_like(cos), torch.ones_like(cos))
    n = n * sign[..., None]
    omega_pi = torch.atan2((n * v).sum(-1), cos)[..., None] * n

    return torch.where(small[..., None], omega_small, torch.where(near_pi[..., None], omega_pi, omega_reg))


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """[..., 6] twist (rho, omega) -> [..., 4, 4] rigid transform."""
    rho, omega = xi[..., :3], xi[..., 3:]
    c = _coefficients((omega * omega).sum(-1), "ABC")
    W = hat(omega)
    W2 = W @ W
    eye = _eye(xi)
    R = eye + c["A"][..., None, None] * W + c["B"][..., None, None] * W2
    V = eye + c["B"][..., None, None] * W + c["C"][..., None, None] * W2
    t = (V @ rho[..., None])[..., 0]
    top = torch.cat([R, t[..., None]], -1)  # [..., 3, 4]
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], -2)


def se3_log(T: torch.Tensor) -> torch.Tensor:
    """[..., 4, 4] rigid transform -> [..., 6] twist (rho, omega), rotation angle in [0, pi]."""
    omega = so3_log(T[..., :3, :3])
    rho = (so3_left_jacobian_inv(omega) @ T[..., :3, 3:4])[..., 0]
    return torch.cat([rho, omega], -1)


def se3_inverse(T: torch.Tensor) -> torch.Tensor:
    """[..., 4, 4] -> [..., 4, 4] inverse of a rigid transform (R^T, -R^T t)."""
    Rt = T[..., :3, :3].transpose(-1, -2)
    t = -(Rt @ T[..., :3, 3:4])
    top = torch.cat([Rt, t], -1)
    return torch.cat([top, T[..., 3:4, :]], -2)


def interpolate(T0: torch.Tensor, T1: torch.Tensor, t: torch.Tensor | float) -> torch.Tensor:
    """SE(3) geodesic T(t) = T0 Exp(t Log(T0^-1 T1)) (paper eq. 2).

    T0, T1: [..., 4, 4]; t: a number or a tensor whose shape broadcasts against the batch shape of
    the poses, e.g. T0, T1 [4, 4] and t [n] -> [n, 4, 4]; T0, T1 [B, 4, 4] and t [n, 1] -> [n, B, 4, 4].
    Equal steps in t give equal relative motions (constant body velocity); t = 0, 1 give T0, T1.
    """
    delta = se3_log(se3_inverse(T0) @ T1)  # [..., 6]
    t = torch.as_tensor(t, dtype=delta.dtype, device=delta.device)
    return T0 @ se3_exp(t[..., None] * delta)


def apply_delta(T: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
    """Left perturbation Exp(xi) T of T [..., 4, 4] by xi [..., 6] = (rho, omega), translation first.

    For a world-to-camera viewmat the delta acts in the camera frame. Optimisers keep a zero-initialised
    [6] or [B, 6] leaf tensor xi and fold it into T (``T = apply_delta(T, xi).detach()``, then
    ``xi.zero_()``) whenever they like; at xi = 0 the Jacobian is finite and equals the usual
    se(3) generators.
    """
    return se3_exp(xi) @ T
