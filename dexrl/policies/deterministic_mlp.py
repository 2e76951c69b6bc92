"""DDPG's deterministic policy: an MLP with ReLU hidden layers and a tanh output (Lillicrap et al. 2016).

The tanh keeps actions in the env's [-1, 1]; the last layer starts in
U(-3e-3, 3e-3), so that the first actions are near zero, as in the DDPG paper.
"""

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["DeterministicMLP", "mlp", "FINAL_INIT"]

FINAL_INIT = 3e-3


def mlp(sizes: Sequence[int]) -> nn.Sequential:
    """Linear layers of the given sizes with ReLU between them; the last layer starts in U(±FINAL_INIT)."""
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    net = nn.Sequential(*layers[:-1])
    nn.init.uniform_(net[-1].weight, -FINAL_INIT, FINAL_INIT)
    nn.init.uniform_(net[-1].bias, -FINAL_INIT, FINAL_INIT)
    return net


class DeterministicMLP(nn.Module):
    """obs -> tanh(MLP(obs)): one action per observation."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int] = (400, 300)) -> None:
        super().__init__()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.net = mlp((self.obs_dim, *self.hidden_sizes, self.act_dim))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))
