"""What dexrl's losses on the Gaussian policy share: the actor, read without touching the input."""

from __future__ import annotations

from tensordict import TensorDictBase
from tensordict.nn import ProbabilisticTensorDictSequential
from torch.distributions import Distribution
from torchrl.objectives import LossModule

__all__ = ["PolicyLoss"]


class PolicyLoss(LossModule):
    """A LossModule on a probabilistic actor, kept as a plain submodule so that its optimizer (Adam for
    BC, NPG's flat step) takes ``actor.parameters()``."""

    def __init__(self, actor: ProbabilisticTensorDictSequential) -> None:
        super().__init__()
        self.actor_network = actor

    @property
    def functional(self) -> bool:
        return False

    def _dist(self, samples: TensorDictBase) -> Distribution:
        """The policy's distribution at samples' observations; samples stay unchanged (the actor writes
        loc and scale into a shallow copy)."""
        return self.actor_network.get_dist(samples.select(*self.actor_network.in_keys).copy())
