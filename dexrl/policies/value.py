"""The released code's value baseline (mjrl MLPBaseline) and its Adam fitter."""

from __future__ import annotations

import copy
import itertools
import math
import warnings
from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ..skipped_update import SkippedUpdate

__all__ = ["ValueBaseline", "ValueFitter", "make_value_module"]


class ValueBaseline(nn.Module):
    """ReLU MLP on [clip(obs, -10, 10) / 10, t/1000, (t/1000)^2, (t/1000)^3, (t/1000)^4].

    The time features let one network fit returns that shrink towards the horizon;
    ``step_count`` (shape [..., 1]) is the step index within the episode, 0 at reset.
    """

    def __init__(self, obs_dim: int, hidden_sizes: Sequence[int] = (128, 128)) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        sizes = (self.obs_dim + 4, *(int(h) for h in hidden_sizes))
        layers = []
        for a, b in itertools.pairwise(sizes):
            layers += [nn.Linear(a, b), nn.ReLU()]
        self.mlp = nn.Sequential(*layers, nn.Linear(sizes[-1], 1))

    def features(self, obs: torch.Tensor, step_count: torch.Tensor) -> torch.Tensor:
        t = step_count.to(obs.dtype) / 1000.0
        return torch.cat([obs.clamp(-10.0, 10.0) / 10.0, t, t**2, t**3, t**4], dim=-1)

    def forward(self, obs: torch.Tensor, step_count: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.features(obs, step_count))


def make_value_module(
    net: ValueBaseline, in_keys: Sequence[str] = ("observation", "step_count"), out_key: str = "state_value"
) -> TensorDictModule:
    """Wrap ``net`` as a TorchRL value module (e.g. for torchrl's GAE)."""
    return TensorDictModule(net, in_keys=list(in_keys), out_keys=[out_key])


class ValueFitter:
    """Regress the baseline on return targets: MSE, Adam with weight decay (mjrl's reg_coef).

    Keeps the Adam state across iterations, as mjrl does, so it is part of ``state_dict``.
    """

    def __init__(
        self,
        net: ValueBaseline,
        lr: float = 1e-3,
        weight_decay: float = 1e-3,
        batch_size: int = 64,
        epochs: int = 2,
    ) -> None:
        self.net = net
        self._linears = list(net.mlp)[::2]  # Linear, ReLU, ..., Linear: once, not per minibatch
        self.batch_size = int(batch_size)
        self.epochs = int(epochs)
        # fused: one kernel per step for all parameters; the 64-sample steps are overhead-bound
        self.optimizer = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay, fused=True)

    def fit(
        self,
        obs: torch.Tensor,
        step_count: torch.Tensor,
        targets: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> dict[str, float]:
        """Run ``epochs`` passes of shuffled minibatches; return the MSE before and after.

        Inputs may have any leading batch shape (e.g. [episodes, steps]); they are flattened.
        """
        dtype = next(self.net.parameters()).dtype
        obs = obs.reshape(-1, self.net.obs_dim).to(dtype)
        step_count = step_count.reshape(-1, 1)
        targets = targets.reshape(-1, 1).to(dtype)
        features = self.net.features(obs, step_count)  # once, not per minibatch
        before = self._mse(features, targets)
        if not math.isfinite(before):  # non-finite targets or inputs would make every weight NaN
            return self._skipped(before, "its loss on this iteration's returns is non-finite")
        saved = copy.deepcopy(self.state_dict())
        for _ in range(self.epochs):
            perm = torch.randperm(len(obs), generator=generator)
            # shuffle once per epoch; the minibatches are then contiguous views
            shuffled = zip(features[perm].split(self.batch_size), targets[perm].split(self.batch_size))
            for x, y in shuffled:
                self._set_mse_gradients(x, y)
                self.optimizer.step()
        after = self._mse(features, targets)
        if not math.isfinite(after):
            self.load_state_dict(saved)
            return self._skipped(before, "it diverged; the baseline is left as it was")
        return {"value_loss_before": before, "value_loss_after": after, "value_skipped": 0.0}

    def _skipped(self, before: float, why: str) -> dict[str, float]:
        warnings.warn(f"value fit skipped: {why}", SkippedUpdate, stacklevel=3)
        return {"value_loss_before": before, "value_loss_after": before, "value_skipped": 1.0}

    @torch.no_grad()
    def _set_mse_gradients(self, x: torch.Tensor, y: torch.Tensor) -> None:
        """Backpropagate mean((mlp(x) - y)^2) through the ReLU MLP by hand into each ``.grad``.

        The same gradients as autograd's (tests/test_losses.py), in about 60 % of the time:
        on minibatches of 64, autograd's per-node bookkeeping is most of a step's cost.
        """
        linears = self._linears
        inputs = [x]  # each layer's input: x, then the ReLU outputs
        for layer in linears[:-1]:
            inputs.append(torch.addmm(layer.bias, inputs[-1], layer.weight.t()).clamp_(min=0.0))
        out = torch.addmm(linears[-1].bias, inputs[-1], linears[-1].weight.t())
        delta = (out - y).mul_(2.0 / y.numel())  # d loss / d out
        for i in reversed(range(len(linears))):
            layer = linears[i]
            layer.weight.grad = delta.t() @ inputs[i]
            layer.bias.grad = delta.sum(0)
            if i:
                delta = (delta @ layer.weight).mul_(inputs[i] > 0)

    @torch.no_grad()
    def _mse(self, features: torch.Tensor, targets: torch.Tensor) -> float:
        return (self.net.mlp(features) - targets).pow(2).mean().item()

    def state_dict(self) -> dict:
        return {"net": self.net.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
