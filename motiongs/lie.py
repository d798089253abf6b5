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
# truncation error at theta = 0.5 is < 3e-16 relative, and above it the closed forms (written without
# cancelling differences where possible) lose at most a few float32 ulps.
_SMALL_THETA2 = 0.25
# The log reads sin(theta) from the antisymmetric part; below this sin^2 it uses arcsin(s)/s as a series.
_SMALL_SIN2 = 0.01
# Below this cos(theta) (theta > 2 pi / 3) the log takes its axis from the symmetric part of R.
_NEAR_PI_COS = -0.5

# Taylor coefficients in theta^2 (k = 0..6) of A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3
# and D = (1 - A / (2B)) / t^2 = sum_k |B_2k+2| / (2k+2)! t^2k (Bernoulli numbers; converges for t < 2 pi).
_BERNOULLI = [1 / 6, 1 / 30, 1 / 42, 1 / 30, 5 / 66, 691 / 2730, 7 / 6]  # |B_2|, |B_4|, ..., |B_14|
_SERIES = [[(-1) ** k / math.factorial(2 * k + 1), (-1) ** k / math.factorial(2 * k + 2),
            (-1) ** k / math.factorial(2 * k + 3), _BERNOULLI[k] / math.factorial(2 * k + 2)] for k in range(7)]
# arcsin(s)/s in s^2 (= theta/sin(theta) for theta < pi/2), 9 terms: error < 1e-17 for s^2 < 0.01
_ASIN = [[math.factorial(2 * k) / (4**k * math.factorial(k) ** 2 * (2 * k + 1))] for k in range(9)]
# hat(omega) = omega @ _HAT (flattened 3x3), vee(W) = W.flatten() @ _HAT.T / 2
_HAT = [[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]]

_constants: dict = {}


def _const(name: str, like: torch.Tensor) -> torch.Tensor:
    """Constant tables on the dtype/device of `like`, built once (no host-to-device copy per call)."""
    key = (name, like.dtype, like.device)
    if key not in _constants:
        table = {"series": _SERIES, "asin": _ASIN, "hat": _HAT, "vee": [list(r) for r in zip(*_HAT)],
                 "eye": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "bottom": [[0, 0, 0, 1]]}[name]
        t = torch.tensor(table, dtype=like.dtype, device=like.device)
        _constants[key] = 0.5 * t if name == "vee" else t
    return _constants[key]


def _horner(x: torch.Tensor, coeffs: torch.Tensor) -> torch.Tensor:
    """x [..., 1], coeffs [K, M] -> [..., M]: sum_k coeffs[k] x^k for M series at once."""
    out = coeffs[-1].expand(*x.shape[:-1], coeffs.shape[1])
    for k in range(coeffs.shape[0] - 2, -1, -1):
        out = torch.addcmul(coeffs[k], out, x)
    return out


def _coefficients(theta2: torch.Tensor) -> torch.Tensor:
    """theta^2 [...] -> [..., 4] = (A, B, C, D), stable and differentiable at 0.

    A = sin t / t, B = (1 - cos t) / t^2, C = (t - sin t) / t^3, D = (1 - A / (2B)) / t^2.
    """
    small = theta2 < _SMALL_THETA2
    # The closed-form branch must not see theta = 0, or torch.where back-propagates 0 * nan = nan.
    t2 = torch.where(small, 1.0, theta2)
    t = t2.sqrt()
    sin = t.sin()
    half_sinc = (0.5 * t).sin() / (0.5 * t)
    A = sin / t
    B = 0.5 * half_sinc * half_sinc  # = (1 - cos t)/t^2 without the cancelling difference
    C = (t - sin) / (t2 * t)
    D = (1.0 - A / (2.0 * B)) / t2
    closed = torch.stack([A, B, C, D], -1)
    return torch.where(small[..., None], _horner(theta2[..., None], _const("series", theta2)), closed)


def hat(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] -> [..., 3, 3] skew-symmetric matrix with hat(a) b = a x b."""
    return (omega @ _const("hat", omega)).unflatten(-1, (3, 3))


def vee(W: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] -> [..., 3]; the inverse of hat on skew matrices (reads the antisymmetric part)."""
    return W.flatten(-2) @ _const("vee", W)


def _rodrigues(omega: torch.Tensor, cols: list[list[int]]) -> torch.Tensor:
    """I + c0 W + c1 W^2 for each (c0, c1) = _coefficients[cols[r]]; omega [..., 3] -> [..., R, 3, 3]."""
    c = _coefficients((omega * omega).sum(-1))  # [..., 4]
    W = hat(omega)
    basis = torch.stack([W, W @ W], -3)  # [..., 2, 3, 3]
    coef = c[..., cols]  # [..., R, 2]
    return (coef[..., None, None] * basis[..., None, :, :, :]).sum(-3) + _const("eye", omega)


def so3_exp(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] axis-angle -> [..., 3, 3] rotation (Rodrigues: I + A W + B W^2)."""
    return _rodrigues(omega, [[0, 1]])[..., 0, :, :]


def so3_left_jacobian(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] -> [..., 3, 3] left Jacobian J = I + B W + C W^2 (the V of the SE(3) exponential)."""
    return _rodrigues(omega, [[1, 2]])[..., 0, :, :]


def so3_left_jacobian_inv(omega: torch.Tensor) -> torch.Tensor:
    """[..., 3] -> [..., 3, 3] inverse left Jacobian I - W / 2 + D W^2 (valid for |omega| < 2 pi)."""
    D = _coefficients((omega * omega).sum(-1))[..., 3]
    W = hat(omega)
    return _const("eye", omega) - 0.5 * W + D[..., None, None] * (W @ W)


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] rotation -> [..., 3] axis-angle with angle in [0, pi]."""
    v = vee(R)  # = sin(theta) n
    cos = 0.5 * (R.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0)  # not clamped: atan2 needs no clamp
    sin2 = (v * v).sum(-1)
    small = (sin2 < _SMALL_SIN2) & (cos > 0)
    near_pi = cos < _NEAR_PI_COS

    # Small angle: omega = (theta / sin theta) v with theta/sin theta = arcsin(s)/s as a series in s^2.
    # Regular: theta = atan2(sin, cos), omega = (theta / sin) v (sin >= 0.1 there; kept away from 0
    # elsewhere so the unused branch has no nan gradients).
    sin = torch.where(small | near_pi, 1.0, sin2).sqrt()
    factor = torch.where(small, _horner(sin2[..., None], _const("asin", R))[..., 0], torch.atan2(sin, cos) / sin)
    omega = factor[..., None] * v

    # Near pi: (R + R^T)/2 - cos I = (1 - cos) n n^T; take the column with the largest diagonal entry,
    # normalise it, orient it along v (sin theta >= 0), then theta = atan2(n . v, cos).
    S = 0.5 * (R + R.transpose(-1, -2)) - cos[..., None, None] * _const("eye", R)
    j = S.diagonal(dim1=-2, dim2=-1).argmax(-1)  # [...]
    col = torch.take_along_dim(S, j[..., None, None].expand(*j.shape, 3, 1), dim=-1)[..., 0]
    # |col| >= (1 - cos) / sqrt(3) > 0.8 in this branch; elsewhere keep sqrt away from 0 (nan gradients)
    col_norm2 = torch.where(near_pi, (col * col).sum(-1), 1.0)
    n = col * col_norm2.rsqrt()[..., None]
    dot = (n * v).sum(-1)
    sign = torch.where(dot < 0, -1.0, 1.0)
    omega_pi = (sign * torch.atan2(sign * dot, cos))[..., None] * n
    return torch.where(near_pi[..., None], omega_pi, omega)


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """[..., 6] twist (rho, omega) -> [..., 4, 4] rigid transform."""
    RV = _rodrigues(xi[..., 3:], [[0, 1], [1, 2]])  # R = I + A W + B W^2, V = I + B W + C W^2
    t = RV[..., 1, :, :] @ xi[..., :3, None]
    top = torch.cat([RV[..., 0, :, :], t], -1)  # [..., 3, 4]
    return torch.cat([top, _const("bottom", xi).expand(*top.shape[:-2], 1, 4)], -2)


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
