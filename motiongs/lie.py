"""SO(3) / SE(3) exponential and logarithm, geodesic interpolation and a 6-vector pose delta.

The torch functions (`se3_exp`, `se3_log`, `interpolate`, ...) are batched over any leading
dimensions, differentiable by autograd, float32 and float64, on any device. `apply_delta` and
`geodesic` (what the optimisers and `motiongs.blur` use) compute the same values on the host in float64
numpy with hand-written backward passes: far fewer operations for the few poses of SLAM.

In the torch functions every coefficient switches to its Taylor series near zero rotation (no 0/0,
finite gradients at exactly zero); near pi the logarithm reads the axis from the symmetric part of R,
where the antisymmetric part vanishes.

Twist order: ``xi = (rho, omega)`` -- translation part first, then rotation (axis times angle), so
``se3_exp(xi)`` = [[Exp(omega), J(omega) rho], [0, 1]] with J the left Jacobian of SO(3).

Poses are 4x4 rigid transforms. The tracker stores world-to-camera "viewmats"; the geodesic
T(t) = T0 Exp(t Log(T0^-1 T1)) traces the same path whichever convention is used (inverting both
endpoints maps the camera-to-world geodesic onto the world-to-camera one), so nothing here depends on it.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from motiongs.data.tum import matrix_to_quat_wxyz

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






# ---------------------------------------------------------------------------------------------------
# Host fast path for the few poses of the SLAM optimisers: float64 numpy, a few dozen array operations
# instead of several hundred tiny torch ops (each one a dispatch, and a kernel launch on a GPU).
#   Exp(t X) = sum_j t^j X^j / j!  (X the 4x4 twist matrix; powers computed once for all t)
#   J_l(xi) = sum_j ad_xi^j / (j+1)!  (SE(3) left Jacobian: Exp(xi + d) = Exp(J_l(xi) d) Exp(xi))
# Backward works with left-perturbation gradients: for out = Exp(eps) out0, dL/deps = h(v_out, out0).


def _series_terms(theta: float) -> int:
    """Terms of sum_j X^j / j! for 1e-18 when the powers of X grow like j theta^(j-1) (theta the angle)."""
    theta = max(theta, 1e-3)
    j, term = 1, 1.0
    while j < 60 and term * j > 1e-18:
        j += 1
        term *= theta / j
    return j + 1


def _np_hat(w: np.ndarray) -> np.ndarray:  # [..., 3] -> [..., 3, 3]
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2], W[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    W[..., 1, 0], W[..., 2, 0], W[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return W


def _np_twist(xi: np.ndarray) -> np.ndarray:  # [..., 6] -> [..., 4, 4] element of se(3)
    X = np.zeros(xi.shape[:-1] + (4, 4))
    X[..., :3, :3] = _np_hat(xi[..., 3:])
    X[..., :3, 3] = xi[..., :3]
    return X


def _np_ad(xi: np.ndarray) -> np.ndarray:  # [..., 6] -> [..., 6, 6] ad_xi = [[W, hat(rho)], [0, W]]
    ad = np.zeros(xi.shape[:-1] + (6, 6))
    ad[..., :3, :3] = ad[..., 3:, 3:] = _np_hat(xi[..., 3:])
    ad[..., :3, 3:] = _np_hat(xi[..., :3])
    return ad


def _np_powers(X: np.ndarray, m: int) -> np.ndarray:  # [..., d, d] -> [m, ..., d, d] = I, X, X^2, ...
    out = [np.broadcast_to(np.eye(X.shape[-1]), X.shape)]
    for _ in range(m - 1):
        out.append(out[-1] @ X)
    return np.stack(out)


def _inv_factorials(m: int, offset: int = 0) -> np.ndarray:  # [m] float64 1 / (j + offset)!
    return np.array([1.0 / math.factorial(j + offset) for j in range(m)])


def _np_unit_coef(m: int) -> np.ndarray:  # [m] 1 / (j+1)!, the series of the left Jacobians
    return _inv_factorials(m, 1)


def _np_left_jacobian(xi: np.ndarray, m: int) -> np.ndarray:  # [..., 6] -> [..., 6, 6]
    return np.einsum("j,j...ab->...ab", _np_unit_coef(m), _np_powers(_np_ad(xi), m))


def _np_inverse(T: np.ndarray) -> np.ndarray:  # [..., 4, 4] rigid -> inverse
    Ti = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    Ti[..., :3, :3] = Rt
    Ti[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    Ti[..., 3, 3] = 1.0
    return Ti


def _np_adjoint(T: np.ndarray) -> np.ndarray:  # [4, 4] -> [6, 6], Exp(Ad_T xi) = T Exp(xi) T^-1
    R = T[:3, :3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = Ad[3:, 3:] = R
    Ad[:3, 3:] = _np_hat(T[:3, 3]) @ R
    return Ad


def _np_log(T: np.ndarray) -> np.ndarray:
    """[4, 4] rigid -> [6] twist. Angle from the (Shepperd) quaternion: theta = 2 atan2(|v|, w), w >= 0,
    well conditioned from 0 to pi; rho solves J(omega) rho = t with J the SO(3) left Jacobian."""
    q = matrix_to_quat_wxyz(T[:3, :3])
    s = float(np.linalg.norm(q[1:]))
    omega = (2.0 * math.atan2(s, q[0]) / s) * q[1:] if s > 0 else np.zeros(3)
    m = _series_terms(float(np.linalg.norm(omega)))
    J = np.einsum("j,jab->ab", _np_unit_coef(m), _np_powers(_np_hat(omega), m))
    return np.concatenate([np.linalg.solve(J, T[:3, 3]), omega])


def _np_h(v_out: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Left-perturbation gradient [..., 6] of a loss with matrix gradient v_out [..., 4, 4] at out."""
    M = v_out @ np.swapaxes(out, -1, -2)
    rot = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    return np.concatenate([M[..., :3, 3], rot], -1)


def _np_tangent_matrix_grad(g: np.ndarray, T: np.ndarray) -> np.ndarray:
    """A matrix gradient [4, 4] at T whose left-perturbation gradient is g [6]: [[hat(g_w)/2, g_r], [0, 0]] T^-T."""
    G = np.zeros((4, 4))
    G[:3, :3] = 0.5 * _np_hat(g[3:])
    G[:3, 3] = g[:3]
    return G @ _np_inverse(T).T


def _host(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().double().numpy()


def _back(x: np.ndarray, like: torch.Tensor) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(x)).to(dtype=like.dtype, device=like.device)


def _sum_to(x: np.ndarray, shape: tuple) -> np.ndarray:
    """Undo numpy broadcasting: sum x down to `shape`."""
    lead = x.ndim - len(shape)
    x = x.sum(axis=tuple(range(lead))) if lead else x
    return x.sum(axis=tuple(i for i, n in enumerate(shape) if n == 1 and x.shape[i] != 1), keepdims=True)


class _ApplyDelta(torch.autograd.Function):
    """Exp(xi) T with exact gradients: v_T = Exp(xi)^T v_out, v_xi = J_l(xi)^T h(v_out, out)."""

    @staticmethod
    def forward(ctx, T, xi):
        T_, xi_ = _host(T), _host(xi)
        m = _series_terms(float(np.linalg.norm(xi_[..., 3:], axis=-1).max(initial=0.0)))
        E = np.einsum("j,j...ab->...ab", _inv_factorials(m), _np_powers(_np_twist(xi_), m))
        out = E @ T_
        ctx.saved = (T_.shape, xi_, E, out, m)
        return _back(out, T)

    @staticmethod
    def backward(ctx, v_out):
        T_shape, xi_, E, out, m = ctx.saved
        v = _host(v_out)
        v_T = _sum_to(np.swapaxes(E, -1, -2) @ v, T_shape)
        h = _sum_to(_np_h(v, out), xi_.shape)
        v_xi = np.einsum("...ab,...a->...b", _np_left_jacobian(xi_, m), h)
        return _back(v_T.reshape(T_shape), v_out), _back(v_xi.reshape(xi_.shape), v_out)


def apply_delta(T: torch.Tensor, xi: torch.Tensor) -> torch.Tensor:
    """Left perturbation Exp(xi) T of T [..., 4, 4] by xi [..., 6] = (rho, omega), translation first.

    For a world-to-camera viewmat the delta acts in the camera frame. Optimisers keep a zero-initialised
    [6] or [B, 6] leaf tensor xi and fold it into T (``T = apply_delta(T, xi).detach()``, then
    ``xi.zero_()``) whenever they like. Computed on the host in float64 with exact gradients to T and
    xi (at xi = 0 they are the se(3) generators); equals ``se3_exp(xi) @ T``, which it falls back to for
    rotations beyond pi (where the power series would need too many terms; no optimiser step gets there).
    """
    if bool((xi[..., 3:].detach().norm(dim=-1) > math.pi).any()):
        return se3_exp(xi) @ T
    return _ApplyDelta.apply(T, xi)


class _Geodesic(torch.autograd.Function):
    """T0 [4, 4], T1 [4, 4], t [n] -> T0 Exp(t_k xi) [n, 4, 4] with xi = Log(T0^-1 T1).

    Backward in left perturbations T <- Exp(eps) T: with h_k the gradient at T(t_k), u_k = Ad_T0^T h_k,
        g_T1 = Ad_T0^-T J_l(xi)^-T sum_k t_k J_l(t_k xi)^T u_k,      g_T0 = sum_k h_k - g_T1,
    returned as matrix gradients that give exactly these on the manifold (`_np_tangent_matrix_grad`).
    """

    @staticmethod
    def forward(ctx, T0, T1, t):
        A, B, ts = _host(T0), _host(T1), _host(t)
        xi = _np_log(_np_inverse(A) @ B)
        m = _series_terms(float(np.linalg.norm(xi[3:])))
        powers_t = ts[:, None] ** np.arange(m)  # [n, m]
        out = A @ np.einsum("nj,jab->nab", powers_t * _inv_factorials(m), _np_powers(_np_twist(xi), m))
        ctx.saved = (A, B, xi, ts, out, powers_t * _np_unit_coef(m), m)
        return _back(out, T0)

    @staticmethod
    def backward(ctx, v_out):
        A, B, xi, ts, out, jl_coef, m = ctx.saved
        h = _np_h(_host(v_out), out)  # [n, 6]
        Ad = _np_adjoint(A)
        P = _np_powers(_np_ad(xi), m)  # [m, 6, 6]
        Jl_t = np.einsum("nj,jab->nab", jl_coef, P)  # J_l(t_k xi)
        s = (ts[:, None] * np.einsum("nab,na->nb", Jl_t, h @ Ad)).sum(0)
        Jl = np.einsum("j,jab->ab", _np_unit_coef(m), P)
        g1 = np.linalg.solve(Jl.T, s) @ np.linalg.inv(Ad)  # Ad^-T y, as a row vector
        g0 = h.sum(0) - g1
        return _back(_np_tangent_matrix_grad(g0, A), v_out), _back(_np_tangent_matrix_grad(g1, B), v_out), None


def geodesic(T0: torch.Tensor, T1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """`interpolate` for one exposure, T0, T1 [4, 4] and t [n] -> [n, 4, 4], computed on the host.

    Same values as `interpolate` (to float64 rounding) at a fraction of its cost. The gradients are
    exact for rigid perturbations of T0 and T1 (any parameterisation that keeps them in SE(3), e.g.
    `apply_delta`); off the manifold they are the tangent-space projection. No gradient flows to t.
    Inputs on a GPU are copied to the host and the result back (two small copies).
    """
    if T0.shape != (4, 4) or T1.shape != (4, 4) or t.dim() != 1:
        raise ValueError(f"geodesic: need T0, T1 [4, 4] and t [n], got {list(T0.shape)}, {list(T1.shape)}, "
                         f"{list(t.shape)}")
    return _Geodesic.apply(T0, T1, t)


def quadratic_path(T0: torch.Tensor, Tm: torch.Tensor, T1: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """A curve through three poses (not in the paper: blur.motion_model "quadratic"), T0, Tm, T1 [4, 4]
    at t = 0, 1/2, 1 and t [n] -> [n, 4, 4]:

        T(t) = Tm Exp(a(t) Log(Tm^-1 T0)) Exp(b(t) Log(Tm^-1 T1)),  a = 2 (t - 1/2)(t - 1),  b = 2 t (t - 1/2)

    (the Lagrange weights of the three times). When Tm is the geodesic's midpoint the two logarithms are
    opposite and T(t) is eq. 2's geodesic from T0 to T1 exactly; otherwise the path bends through Tm,
    with a second-order (constant-acceleration) motion near it. Built from `geodesic` (host, exact
    gradients for rigid perturbations of all three poses)."""
    t = t.to(T0.dtype)
    a, b = 2.0 * (t - 0.5) * (t - 1.0), 2.0 * t * (t - 0.5)
    return geodesic(Tm, T0, a) @ se3_inverse(Tm) @ geodesic(Tm, T1, b)
