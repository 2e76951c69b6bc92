"""Closed-form KL between diagonal Gaussians: the NPG trust region and its Fisher."""

from __future__ import annotations

import torch

__all__ = ["gaussian_kl"]


def gaussian_kl(
    old_loc: torch.Tensor, old_scale: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor
) -> torch.Tensor:
    """Mean over samples of KL(old ‖ new), summed over the last (action) dimension.

    Closed form, so it is twice differentiable in (loc, scale): its Hessian at
    new = old is the Fisher the NPG step needs.
    """
    kl = torch.log(scale / old_scale) + (old_scale.pow(2) + (old_loc - loc).pow(2)) / (2 * scale.pow(2)) - 0.5
    return kl.sum(-1).mean()
