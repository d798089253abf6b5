"""SO(3)/SE(3) exp/log, geodesic interpolation and the 6-vector delta, against float64 oracles.

Oracle: torch.linalg.matrix_exp of the 4x4 twist matrix (the definition of the exponential map).
"""

import math

import pytest
import torch

from motiongs import lie

DTYPES = [torch.float32, torch.float64]
TOL = {torch.float32: 2e-6, torch.float64: 1e-12}


def twist_matrix(xi):  # [..., 6] -> [..., 4, 4] element of se(3)
    M = torch.zeros(*xi.shape[:-1], 4, 4, dtype=xi.dtype)
    M[..., :3, :3] = lie.hat(xi[..., 3:])
    M[..., :3, 3] = xi[..., :3]
    return M


def random_twists(rng, n, angle, dtype=torch.float64):
    """[n, 6] twists with rotation angle exactly `angle` and random axes / translations."""
    axis = torch.randn(n, 3, generator=rng, dtype=torch.float64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    rho = torch.randn(n, 3, generator=rng, dtype=torch.float64)
    return torch.cat([rho, angle * axis], -1).to(dtype)


ANGLES = [0.0, 1e-8, 1e-4, 0.1, 0.49, 0.51, 1.0, 2.0, 2.1, 3.0, math.pi - 1e-6]


def test_hat_vee(rng):
    a, b = torch.randn(2, 5, 3, generator=rng, dtype=torch.float64)
    assert torch.allclose(lie.hat(a) @ b[..., None], torch.cross(a, b, dim=-1)[..., None], atol=1e-14)
    assert torch.equal(lie.vee(lie.hat(a)), a)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("angle", ANGLES)
def test_exp_matches_matrix_exp(rng, dtype, angle):
    xi = random_twists(rng, 16, angle)
    oracle = torch.linalg.matrix_exp(twist_matrix(xi))
    T = lie.se3_exp(xi.to(dtype))
    assert T.dtype == dtype
    assert (T.double() - oracle).abs().max() < TOL[dtype] * 4
    R = lie.so3_exp(xi[:, 3:].to(dtype))
    assert (R.double() - oracle[:, :3, :3]).abs().max() < TOL[dtype] * 4


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("angle", ANGLES)
def test_log_exp_round_trip(rng, dtype, angle):
    xi = random_twists(rng, 16, angle).to(dtype)
    T = lie.se3_exp(xi)
    xi2 = lie.se3_log(T)
    # log(exp(xi)) = xi for angles below pi (the log is unique there); error grows ~ 1/(pi - angle)
    tol = TOL[dtype] * (10 if angle < 3.0 else 1e3)
    assert (xi2 - xi).abs().max() < tol
    assert (lie.se3_exp(xi2) - T).abs().max() < TOL[dtype] * 4


@pytest.mark.parametrize("dtype", DTYPES)
def test_log_at_pi(rng, dtype):
    """At exactly pi, +axis and -axis are both valid; the log must return the same rotation."""
    xi = random_twists(rng, 32, math.pi, torch.float64)
    T = torch.linalg.matrix_exp(twist_matrix(xi)).to(dtype)
    xi2 = lie.se3_log(T)
    assert torch.allclose(xi2[:, 3:].norm(dim=-1).double(), torch.full((32,), math.pi, dtype=torch.float64),
                          atol=TOL[dtype] * 100)
    assert (lie.se3_exp(xi2) - T).abs().max() < TOL[dtype] * 10


def test_left_jacobian_inverse(rng):
    for angle in [0.0, 1e-6, 0.3, 1.5, 3.0]:
        om = random_twists(rng, 8, angle)[:, 3:]
        prod = lie.so3_left_jacobian(om) @ lie.so3_left_jacobian_inv(om)
        assert torch.allclose(prod, torch.eye(3, dtype=torch.float64).expand(8, 3, 3), atol=1e-13)


def test_identity_is_exact():
    for dtype in DTYPES:
        assert torch.equal(lie.se3_exp(torch.zeros(6, dtype=dtype)), torch.eye(4, dtype=dtype))
        assert torch.equal(lie.se3_log(torch.eye(4, dtype=dtype)), torch.zeros(6, dtype=dtype))


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.3, 0.5, 2.0, math.pi - 1e-3])
def test_exp_log_gradcheck(rng, angle):
    xi = random_twists(rng, 3, angle).requires_grad_()
    assert torch.autograd.gradcheck(lie.se3_exp, (xi,), eps=1e-7, atol=1e-6)
    T = lie.se3_exp(xi.detach()).requires_grad_()
    assert torch.autograd.gradcheck(lie.se3_log, (T,), eps=1e-7, atol=1e-5)


@pytest.mark.parametrize("dtype", DTYPES)
def test_gradients_finite_at_zero(dtype):
    """The Taylor branches keep gradients finite at exactly zero rotation (no 0/0 in torch.where)."""
    xi = torch.zeros(6, dtype=dtype, requires_grad=True)
    J = torch.autograd.functional.jacobian(lie.se3_exp, xi)  # [4, 4, 6]
    assert torch.isfinite(J).all()
    # d Exp / d xi_i at 0 is the i-th se(3) generator
    gens = twist_matrix(torch.eye(6, dtype=torch.float64))  # [6, 4, 4]
    assert torch.allclose(J.permute(2, 0, 1).double(), gens, atol=1e-6)
    T = torch.eye(4, dtype=dtype, requires_grad=True)
    JL = torch.autograd.functional.jacobian(lie.se3_log, T)
    assert torch.isfinite(JL).all()
    # and Log is the inverse to first order: d Log(Exp(xi)) / d xi = I at 0
    JLE = torch.autograd.functional.jacobian(lambda x: lie.se3_log(lie.se3_exp(x)), xi)
    assert torch.allclose(JLE.double(), torch.eye(6, dtype=torch.float64), atol=1e-6)


def random_poses(rng, n, angle=2.0):
    ang = torch.rand(n, generator=rng, dtype=torch.float64) * angle
    axis = torch.randn(n, 3, generator=rng, dtype=torch.float64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    xi = torch.cat([torch.randn(n, 3, generator=rng, dtype=torch.float64), ang[:, None] * axis], -1)
    return lie.se3_exp(xi)


@pytest.mark.parametrize("dtype", DTYPES)
def test_interpolate_endpoints_and_shapes(rng, dtype):
    T0, T1 = random_poses(rng, 2).to(dtype)
    t = torch.tensor([0.0, 1.0], dtype=dtype)
    Ts = lie.interpolate(T0, T1, t)
    assert Ts.shape == (2, 4, 4)
    assert (Ts[0] - T0).abs().max() < TOL[dtype]
    assert (Ts[1] - T1).abs().max() < TOL[dtype] * 10
    B0, B1 = random_poses(rng, 3).to(dtype), random_poses(rng, 3).to(dtype)
    assert lie.interpolate(B0, B1, torch.rand(5, 1, generator=rng).to(dtype)).shape == (5, 3, 4, 4)
    assert lie.interpolate(B0, B1, 0.5).shape == (3, 4, 4)


def test_interpolate_constant_velocity(rng):
    """Equal steps in t give equal relative motions, and the path is the one-parameter subgroup."""
    T0, T1 = random_poses(rng, 2, angle=3.0)
    n = 9
    Ts = lie.interpolate(T0, T1, torch.linspace(0, 1, n, dtype=torch.float64))
    steps = lie.se3_inverse(Ts[:-1]) @ Ts[1:]  # [n-1, 4, 4]
    assert torch.allclose(steps, steps[:1].expand_as(steps), atol=1e-12)
    # n-1 equal steps compose to the full relative motion
    total = torch.linalg.matrix_power(steps[0], n - 1)
    assert torch.allclose(T0 @ total, T1, atol=1e-11)
    # symmetric: walking back from T1 traces the same curve
    back = lie.interpolate(T1, T0, 1 - torch.linspace(0, 1, n, dtype=torch.float64))
    assert torch.allclose(back, Ts, atol=1e-11)


def test_interpolate_convention_independent(rng):
    """Interpolating camera-to-world poses and inverting equals interpolating world-to-camera poses."""
    T0, T1 = random_poses(rng, 2, angle=3.0)
    t = torch.rand(7, generator=rng, dtype=torch.float64)
    a = lie.se3_inverse(lie.interpolate(T0, T1, t))
    b = lie.interpolate(lie.se3_inverse(T0), lie.se3_inverse(T1), t)
    assert torch.allclose(a, b, atol=1e-12)


def test_interpolate_differentiable(rng):
    T0, T1 = random_poses(rng, 2)
    t = torch.tensor([0.0, 0.3, 1.0], dtype=torch.float64)
    xi0 = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    xi1 = (1e-3 * torch.randn(6, generator=rng, dtype=torch.float64)).requires_grad_()
    f = lambda a, b: lie.interpolate(lie.apply_delta(T0, a), lie.apply_delta(T1, b), t)
    assert torch.autograd.gradcheck(f, (xi0, xi1), eps=1e-7, atol=1e-6)


def test_apply_delta_is_left_perturbation(rng):
    T = random_poses(rng, 4)
    xi = torch.randn(4, 6, generator=rng, dtype=torch.float64)
    assert torch.allclose(lie.apply_delta(T, xi), torch.linalg.matrix_exp(twist_matrix(xi)) @ T, atol=1e-12)
    assert torch.equal(lie.apply_delta(T, torch.zeros(4, 6, dtype=torch.float64)), T)


def test_adam_recovers_pose(rng):
    """A zero-initialised [6] delta, optimised by Adam, recovers a perturbed pose."""
    T_true = random_poses(rng, 1)[0].float()
    noise = torch.cat([0.1 * torch.randn(3, generator=rng), 0.1 * torch.randn(3, generator=rng)])
    T_init = lie.apply_delta(T_true, noise)
    pts = torch.randn(20, 4, generator=rng)
    pts[:, 3] = 1
    # targets spread about the origin of the left perturbation: drawn far from it (|t| ~ 2), a rotation
    # looks like a translation and Adam's diagonal steps crawl (above 1e-3 after 400 steps: 1 of 300 draws;
    # centred: none of 1000, the largest 1.4e-5)
    pts = pts @ lie.se3_inverse(T_true).T
    target = pts @ T_true.T
    xi = torch.zeros(6, requires_grad=True)
    opt = torch.optim.Adam([xi], lr=0.01)
    for _ in range(400):
        opt.zero_grad()
        loss = ((pts @ lie.apply_delta(T_init, xi).T - target) ** 2).mean()
        loss.backward()
        opt.step()
    err = lie.se3_log(lie.se3_inverse(T_true) @ lie.apply_delta(T_init, xi.detach())).norm()
    assert err < 1e-3 < lie.se3_log(lie.se3_inverse(T_true) @ T_init).norm()


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.05, 1.0, 3.0])
def test_geodesic_fast_path_matches_interpolate(rng, device, dtype, angle):
    """The host fast path gives interpolate's poses and, through rigid deltas, its gradients."""
    T0 = random_poses(rng, 1)[0]
    T1 = lie.se3_exp(random_twists(rng, 1, angle)[0]) @ T0 if angle > 0 else T0.clone()
    T0, T1 = T0.to(dtype=dtype, device=device), T1.to(dtype=dtype, device=device)
    t = torch.rand(7, generator=rng, dtype=torch.float64).to(dtype=dtype, device=device)
    weights = torch.randn(7, 4, 4, generator=rng, dtype=torch.float64).to(dtype=dtype, device=device)
    xi1_init = (1e-3 * torch.randn(6, generator=rng, dtype=torch.float64)).to(dtype=dtype, device=device)
    grads = []
    for fast in (False, True):
        xi0 = torch.zeros(6, dtype=dtype, device=device, requires_grad=True)
        xi1 = xi1_init.clone().requires_grad_()
        if fast:
            out = lie.geodesic(lie.apply_delta(T0, xi0), lie.apply_delta(T1, xi1), t)
        else:
            out = lie.interpolate(lie.se3_exp(xi0) @ T0, lie.se3_exp(xi1) @ T1, t)
        assert out.dtype == dtype and out.device == T0.device
        grads.append((out.detach(), *torch.autograd.grad((weights * out).sum(), (xi0, xi1))))
    tol = TOL[dtype] * (100 if angle >= 3.0 else 10)  # the torch path's own rounding grows near pi
    for a, b in zip(*grads):
        assert (a - b).abs().max() < tol * max(1.0, a.abs().max().item())


def test_geodesic_gradcheck_through_deltas(rng):
    T0, T1 = random_poses(rng, 2, angle=3.0)
    t = torch.tensor([0.0, 0.4, 1.0], dtype=torch.float64)
    xi0 = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    xi1 = (0.1 * torch.randn(6, generator=rng, dtype=torch.float64)).requires_grad_()
    f = lambda a, b: lie.geodesic(lie.apply_delta(T0, a), lie.apply_delta(T1, b), t)
    assert torch.autograd.gradcheck(f, (xi0, xi1), eps=1e-7, atol=1e-6)


@pytest.mark.parametrize("shapes", [((4, 4), (6,)), ((3, 4, 4), (3, 6)), ((4, 4), (3, 6)), ((3, 4, 4), (6,))])
def test_apply_delta_gradcheck(rng, shapes):
    """apply_delta's exact gradients to T (any 4x4, it is linear in T) and to xi, with broadcasting."""
    t_shape, x_shape = shapes
    T = random_poses(rng, 3)[: (t_shape[0] if len(t_shape) == 3 else 1)].reshape(t_shape).requires_grad_()
    xi = torch.randn(x_shape, generator=rng, dtype=torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(lie.apply_delta, (T, xi), eps=1e-7, atol=1e-6)
    assert torch.allclose(lie.apply_delta(T, xi), lie.se3_exp(xi) @ T, atol=1e-12)


def test_geodesic_bad_shapes():
    with pytest.raises(ValueError, match="geodesic"):
        lie.geodesic(torch.eye(4).expand(2, 4, 4), torch.eye(4), torch.zeros(3))


def test_apply_delta_large_rotation(rng):
    """Deltas beyond pi (no optimiser step gets there) still give Exp(xi) T, through the torch path."""
    T = random_poses(rng, 2)
    xi = random_twists(rng, 2, 10.0).requires_grad_()
    out = lie.apply_delta(T, xi)
    assert torch.allclose(out, torch.linalg.matrix_exp(twist_matrix(xi.detach())) @ T, atol=1e-11)
    out.sum().backward()
    assert torch.isfinite(xi.grad).all()


def quadratic_oracle(T0, Tm, T1, t):
    """lie.quadratic_path's formula in the batched torch functions (autograd, float64)."""
    a, b = 2 * (t - 0.5) * (t - 1), 2 * t * (t - 0.5)
    x0, x1 = lie.se3_log(lie.se3_inverse(Tm) @ T0), lie.se3_log(lie.se3_inverse(Tm) @ T1)
    return Tm @ lie.se3_exp(a[:, None] * x0) @ lie.se3_exp(b[:, None] * x1)


def test_quadratic_path_passes_through_its_poses_and_is_the_geodesic_through_its_midpoint(rng):
    T0, T1 = random_poses(rng, 2, angle=0.5)
    mid = lie.interpolate(T0, T1, 0.5)
    ends = torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64)
    t = torch.cat([ends, torch.rand(5, generator=rng, dtype=torch.float64)])
    assert torch.allclose(lie.quadratic_path(T0, mid, T1, t), lie.interpolate(T0, T1, t), atol=1e-12)
    bent = lie.apply_delta(mid, 0.1 * torch.randn(6, generator=rng, dtype=torch.float64))
    path = lie.quadratic_path(T0, bent, T1, t)
    for k, T in enumerate((T0, bent, T1)):
        assert torch.allclose(path[k], T, atol=1e-12)
    assert (path[3:] - lie.interpolate(T0, T1, t[3:])).abs().max() > 1e-3  # off the geodesic elsewhere


def test_quadratic_path_values_and_gradients_match_the_torch_oracle(rng):
    """Through rigid deltas of all three poses (as the optimisers move them), random poses drawn fresh."""
    T0, T1 = random_poses(rng, 2, angle=0.5)
    Tm = lie.apply_delta(lie.interpolate(T0, T1, 0.5), 0.1 * torch.randn(6, generator=rng, dtype=torch.float64))
    t = torch.rand(6, generator=rng, dtype=torch.float64)
    weights = torch.randn(6, 4, 4, generator=rng, dtype=torch.float64)
    init = [1e-3 * torch.randn(6, generator=rng, dtype=torch.float64) for _ in range(3)]
    results = []
    for fast in (True, False):
        xs = [x.clone().requires_grad_() for x in init]
        if fast:
            out = lie.quadratic_path(*(lie.apply_delta(T, x) for T, x in zip((T0, Tm, T1), xs)), t)
        else:
            out = quadratic_oracle(*(lie.se3_exp(x) @ T for T, x in zip((T0, Tm, T1), xs)), t)
        results.append((out.detach(), *torch.autograd.grad((weights * out).sum(), xs)))
    for a, b in zip(*results):
        assert (a - b).abs().max() < 1e-9 * max(1.0, a.abs().max().item())
