"""DDPGfD's loss: torchrl's DDPGLoss plus an n-step critic term and L2 terms (Večerík et al. 2017).

Terms, each sent to one network only:
  loss_actor         -Q(s, μ(s)) with the critic held fixed (DDPGLoss)          -> actor
  loss_value         (Q(s,a) - [r + γ (1-term) Q'(s', μ'(s'))])² (DDPGLoss)    -> critic
  loss_value_nstep   nstep_weight × the same on the n-step target of
                     transitions.py (γ^k in place of γ)                        -> critic
  loss_l2_actor      actor_l2 / 2 × Σ W_actor²  (weight decay on the weights)  -> actor
  loss_l2_value      critic_l2 / 2 × Σ W_critic²                               -> critic
The L2 terms take the layers' weight matrices W, not their biases (the papers regularise the
"weights", as rllab's DDPG does); l2_biases=True takes every parameter.
Targets come from the target networks (delay_actor and delay_value), which
SoftUpdate moves. A batch from the prioritized memory carries "priority_weight"
w = (p^α / p_min^α)^-β, which weights the actor and both critic terms: by default as
torchrl's reduction Σ w · loss / Σ w, their relative sizes within the batch;
with weights_mean=True as Schaul et al.'s mean(w · loss), which also shrinks
the whole batch's terms by mean(w) (beside the unweighted L2 terms).
"td_error" is the per-sample squared 1-step TD error, for the priorities.
With nstep_weight = 0 and no L2 this is plain DDPG.
"""

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import DDPGLoss, ValueEstimators

__all__ = ["DDPGfDLoss"]


class DDPGfDLoss(DDPGLoss):
    def __init__(self, actor_network, value_network, *, gamma: float, nstep_weight: float = 0.0,
                 actor_l2: float = 0.0, critic_l2: float = 0.0, l2_biases: bool = False,
                 weights_mean: bool = False):
        super().__init__(actor_network, value_network, delay_actor=True, delay_value=True)
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.nstep_weight, self.actor_l2, self.critic_l2 = nstep_weight, actor_l2, critic_l2
        self.l2_biases, self.weights_mean = l2_biases, weights_mean

    @staticmethod
    def _nstep_view(batch: TensorDictBase) -> TensorDict:
        """The batch with its n-step window's end as "next" and its length as steps_to_next_obs."""
        nstep = batch["nstep"]
        view = batch.select("observation", "action", "priority_weight", strict=False)
        view["next"] = nstep.select("observation", "reward", "done", "terminated")
        view["steps_to_next_obs"] = nstep["steps"]
        return view

    def _l2(self, params: TensorDictBase, weight: float) -> torch.Tensor:
        return weight / 2 * sum(p.pow(2).sum() for key, p in params.items(True, True)
                                if self.l2_biases or (key if isinstance(key, str) else key[-1]) == "weight")

    def forward(self, batch: TensorDictBase) -> TensorDict:
        out = super().forward(batch)
        zero = torch.zeros(())
        out["loss_value_nstep"] = (self.nstep_weight * self.loss_value(self._nstep_view(batch))[0]
                                   if self.nstep_weight > 0 else zero)
        if self.weights_mean and "priority_weight" in batch.keys():
            # torchrl's Σ w·loss / Σ w times mean(w) is mean(w·loss)
            scale = batch["priority_weight"].mean()
            for key in ("loss_actor", "loss_value", "loss_value_nstep"):
                out[key] = out[key] * scale
        out["loss_l2_actor"] = self._l2(self.actor_network_params, self.actor_l2) if self.actor_l2 > 0 else zero
        out["loss_l2_value"] = self._l2(self.value_network_params, self.critic_l2) if self.critic_l2 > 0 else zero
        return out
