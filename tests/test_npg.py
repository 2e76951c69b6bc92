"""NPG optimizer against direct linear algebra on a tiny Gaussian policy."""

import math

import numpy as np
import pytest
import torch
from torch import nn
from torch.func import functional_call
from torch.nn.utils import parameters_to_vector

from dexrl.optim.npg import NaturalGradient, conjugate_gradient, flat_grad

DTYPE = torch.float64
OBS, ACT, N = 3, 2, 64


class TinyGaussian(nn.Module):
    """Linear mean, state-independent log_std: 3*2 + 2 + 2 = 10 parameters."""

    def __init__(self):
        super().__init__()
        self.mean = nn.Linear(OBS, ACT, dtype=DTYPE)
        self.log_std = nn.Parameter(torch.tensor([-0.3, 0.2], dtype=DTYPE))

    def forward(self, obs):
        return self.mean(obs), self.log_std.expand(obs.shape[0], ACT)


def gaussian_kl(mu0, log_std0, mu1, log_std1):
    """Mean over samples of KL(N0 ‖ N1), diagonal Gaussians, closed form."""
    var0, var1 = (2 * log_std0).exp(), (2 * log_std1).exp()
    kl = log_std1 - log_std0 + (var0 + (mu0 - mu1) ** 2) / (2 * var1) - 0.5
    return kl.sum(-1).mean()


def log_prob(mu, log_std, a):
    return (-0.5 * ((a - mu) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


@pytest.fixture
def problem():
    torch.manual_seed(0)
    pi = TinyGaussian()
    obs = torch.randn(N, OBS, dtype=DTYPE)
    with torch.no_grad():
        mu_old, ls_old = (t.clone() for t in pi(obs))  # no views of live params
        act = mu_old + ls_old.exp() * torch.randn(N, ACT, dtype=DTYPE)
    adv = torch.randn(N, dtype=DTYPE)

    def objective():
        mu, ls = pi(obs)
        return (log_prob(mu, ls, act) * adv).mean()

    def kl_fn():
        mu, ls = pi(obs)
        return gaussian_kl(mu_old, ls_old, mu, ls)

    return pi, obs, objective, kl_fn, (mu_old, ls_old)


def exact_fisher(pi, obs, mu_old, ls_old):
    """Full Hessian of the mean KL at θ_old, w.r.t. the flat parameter vector."""
    names = [n for n, _ in pi.named_parameters()]
    shapes = [p.shape for _, p in pi.named_parameters()]
    theta0 = parameters_to_vector(pi.parameters()).detach()

    def kl_of(theta):
        chunks = torch.split(theta, [math.prod(s) for s in shapes])
        params = {n: c.view(s) for n, c, s in zip(names, chunks, shapes)}
        mu, ls = functional_call(pi, params, (obs,))
        return gaussian_kl(mu_old, ls_old, mu, ls)

    return torch.autograd.functional.hessian(kl_of, theta0)


def take_step(pi, kl_fn, g, **kw):
    before = parameters_to_vector(pi.parameters()).detach().clone()
    info = NaturalGradient(pi.parameters(), **kw).step(g, kl_fn)
    after = parameters_to_vector(pi.parameters()).detach()
    return after - before, info


def test_cg_matches_direct_solve():
    torch.manual_seed(0)
    Q = torch.randn(6, 6, dtype=DTYPE)
    A = Q.T @ Q + torch.eye(6, dtype=DTYPE)
    b = torch.randn(6, dtype=DTYPE)
    x = conjugate_gradient(lambda v: A @ v, b, iters=50, residual_tol=1e-20)
    torch.testing.assert_close(x, torch.linalg.solve(A, b), atol=1e-6, rtol=0)


def test_cg_zero_rhs_returns_zeros_without_calling_Avp():
    def Avp(v):
        raise AssertionError("Avp should not be called for b = 0")

    x = conjugate_gradient(Avp, torch.zeros(5, dtype=DTYPE))
    assert torch.equal(x, torch.zeros(5, dtype=DTYPE))


def test_cg_from_a_start_takes_one_hand_computed_step_then_converges():
    """x0 = b (mjrl's later cg_solve with x_0=g): one iteration is x0 + α r0, r0 = b - A x0."""
    torch.manual_seed(1)
    Q = torch.randn(6, 6, dtype=DTYPE)
    A = Q.T @ Q + torch.eye(6, dtype=DTYPE)
    b = torch.randn(6, dtype=DTYPE)
    r0 = b - A @ b
    one = conjugate_gradient(lambda v: A @ v, b, iters=1, x0=b)
    torch.testing.assert_close(one, b + (r0 @ r0) / (r0 @ A @ r0) * r0, atol=1e-12, rtol=0)
    full = conjugate_gradient(lambda v: A @ v, b, iters=50, residual_tol=1e-20, x0=b)
    torch.testing.assert_close(full, torch.linalg.solve(A, b), atol=1e-6, rtol=0)
    solution = torch.linalg.solve(A, b)
    assert torch.equal(conjugate_gradient(lambda v: A @ v, b, x0=solution), solution)  # r0 ≈ 0, below the stop: no iteration


def mjrl_cg_solve(f_Ax, b, cg_iters=10, residual_tol=1e-10):
    """mjrl's cg_solve (mjrl/utils/cg_solve.py), transcribed: the test comes after each update."""
    x, r = np.zeros_like(b), b.copy()
    p, rdotr = r.copy(), r.dot(r)
    for _ in range(cg_iters):
        z = f_Ax(p)
        v = rdotr / p.dot(z)
        x += v * p
        r -= v * z
        newrdotr = r.dot(r)
        p = r + newrdotr / rdotr * p
        rdotr = newrdotr
        if rdotr < residual_tol:
            break
    return x


@pytest.mark.parametrize("scale", [1.0, 1e-6, 1e-9])
def test_cg_absolute_stop_is_mjrls_cg_solve(scale):
    """stop="absolute" gives mjrl's x for any scale of b; for b·b below the tolerance that is
    one iteration, the Cauchy step (bᵀb / bᵀAb) b, where the relative stop still solves."""
    torch.manual_seed(2)
    Q = torch.randn(8, 8, dtype=DTYPE)
    A = Q.T @ Q + 0.1 * torch.eye(8, dtype=DTYPE)
    b = scale * torch.randn(8, dtype=DTYPE)
    x = conjugate_gradient(lambda v: A @ v, b, stop="absolute")
    expected = mjrl_cg_solve(lambda v: A.numpy() @ v, b.numpy())
    np.testing.assert_allclose(x.numpy(), expected, rtol=1e-10, atol=0)
    relative = conjugate_gradient(lambda v: A @ v, b, stop="relative")
    if scale == 1e-9:  # b·b ≈ 1e-17: mjrl stops after its first iteration
        torch.testing.assert_close(x, (b @ b) / (b @ A @ b) * b, atol=0, rtol=1e-12)
        assert (relative - x).norm() > 0.1 * x.norm()
    torch.testing.assert_close(relative / scale, conjugate_gradient(lambda v: A @ v, b / scale), atol=0, rtol=1e-9)
    with pytest.raises(ValueError, match="stop must be 'relative' or 'absolute', got 'never'"):
        conjugate_gradient(lambda v: A @ v, b, stop="never")


def test_cg_init_gradient_steps_along_one_cg_iteration_from_g(problem):
    pi, obs, objective, kl_fn, (mu_old, ls_old) = problem
    damping, delta = 1e-4, 1e-3
    F = exact_fisher(pi, obs, mu_old, ls_old) + damping * torch.eye(10, dtype=DTYPE)
    g = flat_grad(objective(), pi.parameters()).detach()
    r0 = g - F @ g
    x = g + (r0 @ r0) / (r0 @ F @ r0) * r0
    expected = math.sqrt(delta / (g @ x)) * x
    step, info = take_step(pi, kl_fn, g, step_size=delta, damping=damping, cg_iters=1, cg_init="gradient")
    assert not info["skipped"]
    torch.testing.assert_close(step, expected, atol=1e-9, rtol=1e-7)
    with pytest.raises(ValueError, match="cg_init must be 'zero' or 'gradient', got 'ones'"):
        NaturalGradient(pi.parameters(), step_size=delta, cg_init="ones")


@pytest.mark.parametrize("delta", [1e-2, 1e-4])
def test_step_matches_direct_solve(problem, delta):
    pi, obs, objective, kl_fn, (mu_old, ls_old) = problem
    damping = 1e-4
    F = exact_fisher(pi, obs, mu_old, ls_old) + damping * torch.eye(10, dtype=DTYPE)
    g = flat_grad(objective(), pi.parameters())
    Finv_g = torch.linalg.solve(F, g)
    expected = math.sqrt(2 * delta / (g @ Finv_g)) * Finv_g

    state = {k: v.clone() for k, v in pi.state_dict().items()}
    step, info = take_step(pi, kl_fn, objective(), step_size=delta, damping=damping, cg_iters=10, step_rule="kl")
    assert not info["skipped"]
    torch.testing.assert_close(step, expected, atol=1e-5, rtol=1e-5)
    assert info["predicted_kl"] == pytest.approx(delta, rel=1e-6)
    assert info["gFg"] == pytest.approx((g @ Finv_g).item(), rel=1e-6)

    pi.load_state_dict(state)
    step_mjrl, info_mjrl = take_step(
        pi, kl_fn, objective(), step_size=delta, damping=damping, step_rule="eq4"
    )
    torch.testing.assert_close(step_mjrl * math.sqrt(2), expected, atol=1e-5, rtol=1e-5)
    assert info_mjrl["predicted_kl"] == pytest.approx(delta / 2, rel=1e-6)


def test_kl_after_step_close_to_delta(problem):
    pi, obs, objective, kl_fn, _ = problem
    delta = 1e-4
    take_step(pi, kl_fn, objective(), step_size=delta)  # eq. 4: KL is delta / 2
    with torch.no_grad():
        kl = kl_fn().item()
    assert kl == pytest.approx(delta / 2, rel=0.10)


def test_non_finite_gradient_is_skipped(problem):
    pi, obs, objective, kl_fn, _ = problem
    g = flat_grad(objective(), pi.parameters())
    g[3] = float("nan")
    step, info = take_step(pi, kl_fn, g, step_size=1e-2)
    assert info["skipped"] and "non-finite" in info["reason"]
    assert torch.equal(step, torch.zeros_like(step))


def test_zero_gradient_is_skipped(problem):
    pi, obs, objective, kl_fn, _ = problem
    step, info = take_step(pi, kl_fn, torch.zeros(10, dtype=DTYPE), step_size=1e-2)
    assert info["skipped"] and "not positive" in info["reason"]
    assert torch.equal(step, torch.zeros_like(step))


@pytest.mark.parametrize("scale", [1e3, 1e-8])
@pytest.mark.parametrize("residual_tol", [0.0, 1e-10])
def test_gradient_scale_invariance(problem, scale, residual_tol):
    """c·g gives the same step, also for a g far below CG's tolerance in absolute
    terms (mjrl's absolute test, cg_stop="absolute", stops there after one iteration)."""
    pi, obs, objective, kl_fn, _ = problem
    g = flat_grad(objective(), pi.parameters()).detach()
    state = {k: v.clone() for k, v in pi.state_dict().items()}
    kw = dict(step_size=1e-2, residual_tol=residual_tol)
    step1, _ = take_step(pi, kl_fn, g, **kw)
    pi.load_state_dict(state)
    step_scaled, info = take_step(pi, kl_fn, scale * g, **kw)
    assert not info["skipped"]
    torch.testing.assert_close(step_scaled, step1, atol=0, rtol=1e-9)


def test_works_in_float32():
    """Default dtype path: a step is taken and its KL is near δ."""
    torch.manual_seed(1)
    pi = nn.Sequential(nn.Linear(4, 8), nn.Tanh(), nn.Linear(8, 2))
    log_std = nn.Parameter(torch.zeros(2))
    obs = torch.randn(256, 4)
    with torch.no_grad():
        mu_old = pi(obs)
    ls_old = log_std.detach().expand(256, 2).clone()
    params = list(pi.parameters()) + [log_std]

    def kl_fn():
        return gaussian_kl(mu_old, ls_old, pi(obs), log_std.expand(256, 2))

    act = mu_old + torch.randn(256, 2)
    adv = torch.randn(256)
    obj = (log_prob(pi(obs), log_std.expand(256, 2), act) * adv).mean()
    info = NaturalGradient(params, step_size=1e-3, cg_iters=10, step_rule="kl").step(obj, kl_fn)
    assert not info["skipped"]
    with torch.no_grad():
        assert kl_fn().item() == pytest.approx(1e-3, rel=0.2)
