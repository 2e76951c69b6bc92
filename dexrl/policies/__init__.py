"""Gaussian MLP policies (NPG/DAPG) and deterministic ones (DDPG), their TorchRL actors, and policy files."""

from .deterministic_mlp import DeterministicMLP
from .gaussian_mlp import GaussianMLP, make_actor
from .io import load_policy, load_task_policy, policy_actor, policy_from_record, policy_record, save_policy

__all__ = ["GaussianMLP", "DeterministicMLP", "make_actor", "policy_actor", "load_policy", "load_task_policy",
           "save_policy", "policy_record", "policy_from_record"]
