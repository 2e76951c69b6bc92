"""The mjrl Gaussian MLP policy as a torch module, and its TorchRL actor."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import InteractionType, TensorDictModule
from torch import nn
from torchrl.modules import IndependentNormal, ProbabilisticActor

__all__ = ["GaussianMLP", "make_actor", "check_sizes", "PolicySizeMismatch"]


class PolicySizeMismatch(ValueError):
    """A policy's input or output size does not fit the task; sizes: the policy's (obs, act)."""

    def __init__(self, message: str, sizes: tuple[int, int]):
        super().__init__(message)
        self.sizes = sizes


def check_sizes(path, file_obs: int, file_act: int, obs_dim: int | None, act_dim: int | None) -> None:
    """Refuse a policy whose input or output size does not fit the task."""
    sizes = (int(file_obs), int(file_act))
    if obs_dim is not None and int(obs_dim) != file_obs:
        raise PolicySizeMismatch(f"policy {path} takes observations of size {file_obs}, the task gives "
                                 f"{int(obs_dim)}", sizes)
    if act_dim is not None and int(act_dim) != file_act:
        raise PolicySizeMismatch(f"policy {path} outputs actions of size {file_act}, the task expects "
                                 f"{int(act_dim)}", sizes)


class GaussianMLP(nn.Module):
    """tanh MLP mean with fixed input/output normalisation and a state-independent log-std.

    ``loc = MLP((obs - in_shift) / (in_scale + 1e-8)) * out_scale + out_shift``,
    ``scale = exp(log_std)``. The last layer starts scaled by 0.01 (as in mjrl).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int] = (32, 32),
        init_log_std: float = 0.0,
        min_log_std: float = -3.0,
    ) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.min_log_std = float(min_log_std)
        sizes = (self.obs_dim, *self.hidden_sizes, self.act_dim)
        self.init_log_std = float(init_log_std)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.log_std = nn.Parameter(torch.empty(self.act_dim))
        self._shrink_last_layer_and_reset_log_std()
        self.register_buffer("in_shift", torch.zeros(self.obs_dim))
        self.register_buffer("in_scale", torch.ones(self.obs_dim))
        self.register_buffer("out_shift", torch.zeros(self.act_dim))
        self.register_buffer("out_scale", torch.ones(self.act_dim))

    @torch.no_grad()
    def _shrink_last_layer_and_reset_log_std(self) -> None:
        self.layers[-1].weight.mul_(0.01)
        self.layers[-1].bias.mul_(0.01)
        self.log_std.fill_(self.init_log_std)

    def reset_parameters(self) -> None:
        """A fresh initialisation drawn as at construction; the normalisation is kept."""
        for layer in self.layers:
            layer.reset_parameters()
        self._shrink_last_layer_and_reset_log_std()

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = (obs - self.in_shift) / (self.in_scale + 1e-8)
        for layer in self.layers[:-1]:
            h = torch.tanh(layer(h))
        loc = self.layers[-1](h) * self.out_scale + self.out_shift
        return loc, self.log_std.exp().expand_as(loc)

    @torch.no_grad()
    def set_transformations(self, in_shift=None, in_scale=None, out_shift=None, out_scale=None) -> None:
        """Set the normalisation buffers (``None`` keeps the current value)."""
        for name, value in (
            ("in_shift", in_shift),
            ("in_scale", in_scale),
            ("out_shift", out_shift),
            ("out_scale", out_scale),
        ):
            if value is None:
                continue
            buf = getattr(self, name)
            value = torch.as_tensor(value, dtype=buf.dtype, device=buf.device)
            if value.shape != buf.shape:
                raise ValueError(f"{name} must have shape {tuple(buf.shape)}, got {tuple(value.shape)}")
            buf.copy_(value)

    @torch.no_grad()
    def clamp_log_std_(self) -> None:
        """Clamp ``log_std`` below at ``min_log_std``, in place."""
        self.log_std.clamp_(min=self.min_log_std)


def make_actor(
    net: GaussianMLP, in_key: str = "observation", out_key: str = "action"
) -> ProbabilisticActor:
    """Wrap ``net`` as a stochastic TorchRL actor (IndependentNormal, writes the log-prob).

    Sampling by default; the mean (``loc``) under ``set_exploration_type(DETERMINISTIC)``.
    No tanh squashing: the environment clips actions.
    """
    module = TensorDictModule(net, in_keys=[in_key], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        out_keys=[out_key],
        distribution_class=IndependentNormal,
        distribution_kwargs={"tanh_loc": False},
        return_log_prob=True,
        default_interaction_type=InteractionType.RANDOM,
    )
