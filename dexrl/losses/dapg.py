"""DAPG's augmented policy-gradient surrogate (paper section VI-B, eq. 6)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential

from .policy_loss import PolicyLoss

__all__ = ["DAPGLoss"]

WEIGHTINGS = ("paper", "constant")


class DAPGLoss(PolicyLoss):
    """Surrogate whose gradient is eq. 6's g_aug, divided by N_rl.

    ``g_aug = Σ_rl ∇ln π(a|s) A(s,a) + Σ_demo ∇ln π(a|s) w``, so

    - ``loss_pg = -Σ_rl ln π(a|s) A / N_rl``
    - ``loss_demo = -Σ_demo ln π(a|s) w / N_rl`` (0 without demos or with lam0 = 0)

    Both terms share the 1/N_rl so their ratio is eq. 6's; the normalized NPG step does
    not depend on that common scale. With lam0 = 0 this is plain NPG's surrogate.

    The demo weight ``w`` depends on the iteration k:

    - ``weighting="paper"``: ``w = lam0 * lam1**k * max_rl A``, with A as given
      (whitened or raw: the caller's choice). Paper: lam0 = 0.1, lam1 = 0.95.
    - ``weighting="constant"`` (the released code since mid-2018): the RL advantages are
      first divided by ``std(A) + 1e-8``, then ``w = lam0 * lam1**k``; its config uses
      lam0 = 0.01, lam1 = 0.95.

    Input: a tensordict with batch_size [] holding ``"rl"`` ([N_rl]: observation, action,
    advantage), optionally ``"demo"`` ([N_demo]: observation, action), and the scalar
    ``"iteration"`` k. Also returns the detached ``demo_weight`` w for logging.
    The actor is kept as a plain submodule so an NPG optimizer can take ``actor.parameters()``.
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable input keys (``set_keys``); the observation key is the actor's in_keys.

        Attributes:
            rl: sub-tensordict of on-policy samples. Defaults to ``"rl"``.
            demo: sub-tensordict of demonstration samples. Defaults to ``"demo"``.
            iteration: the scalar iteration index k. Defaults to ``"iteration"``.
            action: the action inside each sub-tensordict. Defaults to ``"action"``.
            advantage: the advantage inside ``rl``. Defaults to ``"advantage"``.
        """

        rl: str = "rl"
        demo: str = "demo"
        iteration: str = "iteration"
        action: str = "action"
        advantage: str = "advantage"

    default_keys = _AcceptedKeys

    def __init__(
        self,
        actor: ProbabilisticTensorDictSequential,
        weighting: str = "paper",
        lam0: float = 0.1,
        lam1: float = 0.95,
    ) -> None:
        if weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
        super().__init__(actor)
        self.weighting = weighting
        self.lam0 = float(lam0)
        self.lam1 = float(lam1)

    @property
    def in_keys(self) -> list:
        keys = self.tensor_keys
        per_sample = [*self.actor_network.in_keys, keys.action]
        return [
            *((keys.rl, k) for k in [*per_sample, keys.advantage]),
            *((keys.demo, k) for k in per_sample),
            keys.iteration,
        ]

    @property
    def out_keys(self) -> list:
        return ["loss_pg", "loss_demo", "demo_weight"]

    def _log_prob(self, samples: TensorDictBase) -> torch.Tensor:
        return self._dist(samples).log_prob(samples.get(self.tensor_keys.action))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        rl = tensordict.get(self.tensor_keys.rl)
        log_prob = self._log_prob(rl)
        adv = rl.get(self.tensor_keys.advantage).detach().reshape(log_prob.shape)
        n_rl = adv.numel()
        decay = self.lam0 * self.lam1 ** torch.as_tensor(
            tensordict.get(self.tensor_keys.iteration), dtype=adv.dtype
        )
        if self.weighting == "paper":
            w = decay * adv.max()
        else:
            adv = adv / (adv.std(correction=0) + 1e-8)
            w = decay
        loss_pg = -(log_prob * adv).sum() / n_rl
        demo = tensordict.get(self.tensor_keys.demo, None)
        if demo is None or self.lam0 == 0.0:
            loss_demo = torch.zeros((), dtype=loss_pg.dtype)
        else:
            loss_demo = -(self._log_prob(demo) * w).sum() / n_rl
        return TensorDict(
            {"loss_pg": loss_pg, "loss_demo": loss_demo, "demo_weight": w.detach()}, batch_size=[]
        )
