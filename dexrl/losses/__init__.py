"""Losses: behaviour cloning, DAPG's augmented policy gradient (both PolicyLosses), and the Gaussian KL."""

from .bc import BCLoss, behaviour_cloning, set_normalisation_from_demos
from .dapg import DAPGLoss
from .kl import gaussian_kl

__all__ = ["BCLoss", "DAPGLoss", "behaviour_cloning", "gaussian_kl", "set_normalisation_from_demos"]
