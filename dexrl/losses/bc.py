"""Behaviour cloning on the demonstrations (paper eq. 5), the pretraining step of DAPG."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from dexrl.policies.gaussian_mlp import GaussianMLP, make_actor

from ..skipped_update import SkippedUpdate
from .policy_loss import PolicyLoss

__all__ = ["BCLoss", "behaviour_cloning", "set_normalisation_from_demos"]

LOSS_TYPES = ("nll", "mse")


class BCLoss(PolicyLoss):
    """Behaviour-cloning loss on (observation, action) pairs.

    ``loss_type="nll"`` is the paper's eq. 5, maximum likelihood: ``-mean log π(a|s)``,
    which learns the mean and the log-std together. ``loss_type="mse"`` is the released
    code: MSE between the policy mean and the demo action (the log-std gets no gradient;
    :func:`behaviour_cloning` sets it from the demos afterwards).
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable input keys (``set_keys``); the observation key is the actor's in_keys.

        Attributes:
            action: the demonstrated action. Defaults to ``"action"``.
        """

        action: str = "action"

    default_keys = _AcceptedKeys

    def __init__(self, actor: ProbabilisticTensorDictSequential, loss_type: str = "nll") -> None:
        if loss_type not in LOSS_TYPES:
            raise ValueError(f"loss_type must be one of {LOSS_TYPES}, got {loss_type!r}")
        super().__init__(actor)
        self.loss_type = loss_type

    @property
    def in_keys(self) -> list:
        return [*self.actor_network.in_keys, self.tensor_keys.action]

    @property
    def out_keys(self) -> list:
        return ["loss_bc"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        dist = self._dist(tensordict)
        action = tensordict.get(self.tensor_keys.action)
        if self.loss_type == "nll":
            loss = -dist.log_prob(action).mean()
        else:
            loss = (dist.mean - action).pow(2).mean()
        return TensorDict({"loss_bc": loss}, batch_size=[])


def behaviour_cloning(
    net: GaussianMLP,
    observations,
    actions,
    epochs: int = 5,
    batch_size: int = 32,
    lr: float = 1e-3,
    loss_type: str = "nll",
    generator: torch.Generator | None = None,
) -> list[float]:
    """Fit ``net`` to the demos with Adam on shuffled minibatches; return each epoch's mean loss.

    ``log_std`` is clamped at ``net.min_log_std`` after every step, as after an NPG update.
    With ``loss_type="mse"`` it is then set to log(std of the demo actions per dim), as the
    released code does. Demo actions are used as recorded, even outside [-1, 1].
    """
    dtype = net.log_std.dtype
    obs = torch.as_tensor(observations, dtype=dtype).reshape(-1, net.obs_dim)
    act = torch.as_tensor(actions, dtype=dtype).reshape(-1, net.act_dim)
    loss_fn = BCLoss(make_actor(net), loss_type=loss_type)
    optimizer = torch.optim.Adam(net.parameters(), lr=lr)
    history, skipped = [], 0
    for _ in range(epochs):
        losses = []
        for idx in torch.randperm(len(obs), generator=generator).split(batch_size):
            batch = TensorDict(observation=obs[idx], action=act[idx], batch_size=[len(idx)])
            loss = loss_fn(batch)["loss_bc"]
            optimizer.zero_grad()
            loss.backward()
            value = loss.item()
            gradient = torch.nn.utils.get_total_norm([p.grad for p in net.parameters() if p.grad is not None])
            if not (math.isfinite(value) and torch.isfinite(gradient)):  # the step would make parameters NaN
                skipped += 1
                continue
            optimizer.step()
            net.clamp_log_std_()
            losses.append(value)
        history.append(float(np.mean(losses)) if losses else float("nan"))
    if skipped:
        warnings.warn(f"behaviour cloning skipped {skipped} minibatch step(s) with a non-finite loss or gradient",
                      SkippedUpdate, stacklevel=2)
    if loss_type == "mse":
        with torch.no_grad():
            net.log_std.copy_(act.std(0, correction=0).log())
        net.clamp_log_std_()
    return history


def set_normalisation_from_demos(net: GaussianMLP, observations, actions) -> None:
    """Set the policy's fixed normalisation to the demos' mean and std (what mjrl does with BC).

    in_shift/in_scale from the observations, out_shift/out_scale from the actions
    (population std, as numpy; the policy adds 1e-8 to in_scale itself).
    The released door expert's transforms equal these exactly.
    """
    obs = np.asarray(observations, dtype=np.float64).reshape(-1, net.obs_dim)
    act = np.asarray(actions, dtype=np.float64).reshape(-1, net.act_dim)
    net.set_transformations(
        in_shift=obs.mean(0), in_scale=obs.std(0), out_shift=act.mean(0), out_scale=act.std(0)
    )
