"""DDPG's critic Q(s, a): an MLP on the concatenated observation and action (ReLU, last layer near zero)."""

from collections.abc import Sequence

import torch
from torch import nn

from ..policies.deterministic_mlp import mlp

__all__ = ["QCritic"]


class QCritic(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int] = (400, 300)) -> None:
        super().__init__()
        self.net = mlp((int(obs_dim) + int(act_dim), *(int(h) for h in hidden_sizes), 1))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([observation, action], -1))
