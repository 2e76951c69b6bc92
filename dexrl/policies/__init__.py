"""Gaussian MLP policies, their TorchRL actor, and policy files."""

from .gaussian_mlp import GaussianMLP, make_actor
from .io import load_policy, policy_from_record, policy_record, save_policy

__all__ = ["GaussianMLP", "make_actor", "load_policy", "save_policy", "policy_record", "policy_from_record"]
