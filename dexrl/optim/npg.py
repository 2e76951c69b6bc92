"""Natural policy gradient step (paper eqs. 2-4, mjrl's ``npg_cg``).

TorchRL has no natural-gradient optimizer, so this one is generic: it works on
any list of parameters, any objective and any KL, and knows nothing about
policies or tensordicts. One call to :meth:`NaturalGradient.step`:

1. g = ∇θ objective (DAPG's: its augmented objective, eq. 6; or a flat gradient given directly),
2. Fisher-vector products F v = ∇²θ KL(π_old ‖ π_θ) · v + damping · v
   (Hessian-vector products of the mean KL by double back-prop),
3. x ≈ F⁻¹ g by conjugate gradient,
4. θ ← θ + α x with α = sqrt(δ / gᵀx) (step_rule="eq4": a step's KL is then
   about δ/2, as in the paper and mjrl) or sqrt(2δ / gᵀx) ("kl": about δ).
"""

from __future__ import annotations

import math
from typing import Callable, Iterable, Literal

import torch
from torch import Tensor

__all__ = ["CG_INITS", "CG_STOPS", "STEP_RULES", "conjugate_gradient", "flat_grad", "NaturalGradient"]

STEP_RULES = ("eq4", "kl")  # NaturalGradient's step_rule values
CG_INITS = ("zero", "gradient")  # and its cg_init values
CG_STOPS = ("relative", "absolute")  # and its cg_stop values


def conjugate_gradient(
    Avp: Callable[[Tensor], Tensor],
    b: Tensor,
    iters: int = 10,
    residual_tol: float = 1e-10,
    x0: Tensor | None = None,
    stop: Literal["relative", "absolute"] = "relative",
) -> Tensor:
    """Solve A x = b for symmetric positive-definite A given only x ↦ A x.

    Starts from ``x0`` (default 0); b = 0 from x0 = 0 returns zeros without calling ``Avp``.
    ``stop="relative"`` (default): stop before an iteration once r·r <= ``residual_tol`` · b·b,
    so c·b gives c·x for any scale c. ``stop="absolute"``: mjrl's ``cg_solve``, which tests
    r·r < ``residual_tol`` after each iteration, so at least one is made; for a small b
    (b·b below the tolerance, e.g. DAPG's demo term alone once λ0 λ1^k has decayed) from
    x0 = 0 the first is the Cauchy step (bᵀb / bᵀAb) b, where CG stops unless its residual grew
    past the tolerance (CG's residual need not fall at each iteration).
    A is never formed: for a policy it would be n_params² entries.
    """
    if stop not in CG_STOPS:
        raise ValueError(f"stop must be {' or '.join(map(repr, CG_STOPS))}, got {stop!r}")
    x = torch.zeros_like(b) if x0 is None else x0.clone()
    r = b.clone() if x0 is None else b - Avp(x)  # residual b - A x
    p = r.clone()  # search direction
    rdotr = r @ r
    if rdotr == 0:  # already solved (b = 0 from x0 = 0): nothing to do in either rule
        return x
    relative = stop == "relative"
    tol = residual_tol * (b @ b) if relative else residual_tol
    for _ in range(iters):
        if relative and rdotr <= tol:
            break
        Ap = Avp(p)
        alpha = rdotr / (p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        new_rdotr = r @ r
        p = r + (new_rdotr / rdotr) * p
        rdotr = new_rdotr
        if not relative and rdotr < tol:
            break
    return x


def flat_grad(
    output: Tensor,
    params: Iterable[Tensor],
    retain_graph: bool | None = None,
    create_graph: bool = False,
) -> Tensor:
    """∇ output w.r.t. ``params`` as one flat vector.

    Parameters the output does not depend on get zeros (rather than ``None``)
    so the vector always lines up with ``parameters_to_vector(params)``.
    """
    params = list(params)
    grads = torch.autograd.grad(
        output, params, retain_graph=retain_graph, create_graph=create_graph, allow_unused=True
    )
    return torch.cat(
        [(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(grads, params)]
    )


class NaturalGradient:
    """Normalized natural-gradient ascent: θ ← θ + α F⁻¹g.

    The step size δ is a KL budget, not a learning rate. With x = F⁻¹g, the
    quadratic model of the KL after a step α x is ½ α² xᵀF x = ½ α² gᵀF⁻¹g.

    - ``step_rule="eq4"`` (default): α = sqrt(δ / gᵀF⁻¹g), the paper's eq. 4
      and the released mjrl code alike; the predicted KL of a step is δ/2.
    - ``step_rule="kl"``: set that model equal to δ, ½ α² gᵀF⁻¹g = δ
      ⇒ α = sqrt(2δ / gᵀF⁻¹g), so δ is the KL of the step (the trust-region
      reading, as in TRPO); the step is sqrt(2) times larger.

    Scale invariance: x is linear in g and α ∝ 1/sqrt(gᵀF⁻¹g), so replacing g
    by c·g (c > 0) leaves α x unchanged; only the direction of g matters.
    ``cg_stop="relative"`` (default) keeps that true of CG's early stop too;
    ``cg_stop="absolute"`` is mjrl's test (see :func:`conjugate_gradient`).

    ``damping`` adds damping·v to every Fisher-vector product, keeping F
    positive definite when the sample Fisher is (near) singular.

    ``cg_init``: where CG starts. ``"zero"`` (default): x₀ = 0, as in the spec and
    mjrl's ``cg_solve`` of 2018, which ignored its ``x_0`` argument; ``"gradient"``:
    x₀ = g, as mjrl's later ``cg_solve`` does with the ``x_0=g`` its NPG and DAPG
    pass. Ten CG iterations are far from F⁻¹g on a policy's Fisher, so the start
    changes the direction taken (docs/algorithms.md).
    """

    def __init__(
        self,
        params: Iterable[torch.nn.Parameter],
        step_size: float,
        damping: float = 1e-4,
        cg_iters: int = 10,
        step_rule: Literal["eq4", "kl"] = "eq4",
        residual_tol: float = 1e-10,
        cg_init: Literal["zero", "gradient"] = "zero",
        cg_stop: Literal["relative", "absolute"] = "relative",
    ):
        if step_rule not in STEP_RULES:
            raise ValueError(f"step_rule must be {' or '.join(map(repr, STEP_RULES))}, got {step_rule!r}")
        if cg_init not in CG_INITS:
            raise ValueError(f"cg_init must be {' or '.join(map(repr, CG_INITS))}, got {cg_init!r}")
        if cg_stop not in CG_STOPS:
            raise ValueError(f"cg_stop must be {' or '.join(map(repr, CG_STOPS))}, got {cg_stop!r}")
        if not 0 < step_size < math.inf:
            raise ValueError(f"step_size must be > 0 and finite, got {step_size}")
        self.params = [p for p in params if p.requires_grad]
        self.step_size = step_size
        self.damping = damping
        self.cg_iters = cg_iters
        self.step_rule = step_rule
        self.residual_tol = residual_tol
        self.cg_init = cg_init
        self.cg_stop = cg_stop
        self._numel = sum(p.numel() for p in self.params)

    def _gradient(self, surrogate: Tensor) -> Tensor:
        """Accept either a scalar objective (differentiated here) or a flat g."""
        if surrogate.dim() == 0:
            if not surrogate.requires_grad:
                raise ValueError("scalar objective does not require grad")
            return flat_grad(surrogate, self.params).detach()
        if surrogate.shape != (self._numel,):
            raise ValueError(
                f"flat gradient must have shape ({self._numel},), got {tuple(surrogate.shape)}"
            )
        return surrogate.detach()

    def fisher_vector_product(self, kl_fn: Callable[[], Tensor]) -> Callable[[Tensor], Tensor]:
        """v ↦ (∇²KL + damping·I) v, with one KL forward pass shared by all calls.

        ``kl_fn`` must return the mean KL(π_old ‖ π_θ) with π_old detached, so
        its gradient is zero at θ = θ_old and its Hessian there is the Fisher.
        """
        kl = kl_fn()
        grad_kl = flat_grad(kl, self.params, create_graph=True)

        def Fvp(v: Tensor) -> Tensor:
            hv = flat_grad(grad_kl @ v, self.params, retain_graph=True)
            return hv + self.damping * v

        return Fvp

    def step(self, surrogate: Tensor, kl_fn: Callable[[], Tensor]) -> dict:
        """Take one normalized NPG step in place; return diagnostics.

        ``surrogate``: scalar objective to *maximise* or its flat gradient.
        If g or F⁻¹g is non-finite, or gᵀF⁻¹g <= 0 (e.g. g = 0), the
        parameters are left untouched and ``skipped=True`` with a ``reason``
        is returned; the caller should log it.
        """
        g = self._gradient(surrogate)
        info = {
            "skipped": False,
            "reason": None,
            "grad_norm": g.norm().item(),
            "alpha": 0.0,
            "gFg": float("nan"),
            "step_norm": 0.0,
            "predicted_kl": 0.0,
        }

        def skip(reason: str) -> dict:
            info.update(skipped=True, reason=reason)
            return info

        if not torch.isfinite(g).all():
            return skip("non-finite gradient")

        Fvp = self.fisher_vector_product(kl_fn)
        x0 = g if self.cg_init == "gradient" else None
        x = conjugate_gradient(Fvp, g, iters=self.cg_iters, residual_tol=self.residual_tol, x0=x0,
                               stop=self.cg_stop)
        if not torch.isfinite(x).all():
            return skip("non-finite natural gradient (CG)")
        gFg = (g @ x).item()  # ≈ gᵀF⁻¹g
        info["gFg"] = gFg
        if not (gFg > 0 and math.isfinite(gFg)):
            return skip(f"gᵀF⁻¹g = {gFg:.3g} is not positive")

        kl_scale = 2.0 if self.step_rule == "kl" else 1.0
        alpha = math.sqrt(kl_scale * self.step_size / gFg)
        full_step = alpha * x
        if not (math.isfinite(alpha) and torch.isfinite(full_step).all()):  # gᵀF⁻¹g so small that α overflows
            return skip(f"non-finite step (α = {alpha:.3g})")
        # Quadratic KL model with the actual (damped) F, one extra Fvp.
        predicted_kl = 0.5 * (full_step @ Fvp(full_step)).item()

        with torch.no_grad():
            offset = 0
            for p in self.params:
                n = p.numel()
                p.add_(full_step[offset : offset + n].view_as(p))
                offset += n

        info.update(
            alpha=alpha,
            step_norm=full_step.norm().item(),
            predicted_kl=predicted_kl,
        )
        return info
