"""NPG, BC and DAPG as one on-policy agent (paper sections V and VI).

One iteration: GAE advantages on the sampled episodes (torchrl's estimator with
the time-feature value baseline), whitened as mjrl does (whiten_advantages=False:
raw, as eq. 6 is written) — or zero when every sampled reward is the same, so that
no step follows the baseline's noise (flat_advantages="whiten": kept anyway, as
mjrl); the gradient of eq. 6 from
`DAPGLoss` (its demo term vanishes for lam0 = 0, which is NPG); one normalized
natural-gradient step; the log-std floor; the value baseline refitted on
discounted returns. BC pretraining on the demonstrations comes first; with
bc_candidates > 1 it trains that many clones and keeps the one whose own sampled
episodes succeed most often (an option beyond the paper: docs/algorithms.md).
"""

import copy
import math
import warnings
from collections.abc import Callable
from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives.value import GAE
from torchrl.objectives.value.functional import reward2go

from ..collectors import EpisodeStats
from ..config import PolicyGradientConfig, one_of
from ..losses import DAPGLoss, behaviour_cloning, gaussian_kl, set_normalisation_from_demos
from ..losses.bc import LOSS_TYPES
from ..losses.dapg import WEIGHTINGS
from ..optim.npg import CG_INITS, CG_STOPS, STEP_RULES, NaturalGradient
from ..policies import GaussianMLP, make_actor, policy_record
from ..policies.value import ValueBaseline, ValueFitter, make_value_module
from ..skipped_update import SkippedUpdate

FLAT_ADVANTAGES = ("zero", "whiten")  # PolicyGradientConfig.flat_advantages values


def demo_tensors(demos: list[dict]) -> TensorDict:
    """All demonstration steps as one [N_demo] TensorDict of observations and actions."""
    obs = torch.cat([torch.as_tensor(d["observations"], dtype=torch.float32) for d in demos])
    act = torch.cat([torch.as_tensor(d["actions"], dtype=torch.float32) for d in demos])
    return TensorDict(observation=obs, action=act, batch_size=[len(obs)])


class PolicyGradientAgent:
    """The policy, its value baseline, and the update of one NPG/DAPG iteration."""

    @staticmethod
    def checks(cfg: PolicyGradientConfig, task) -> list[tuple]:
        """(ok, key, expected, got) for each value of the family."""
        return [
            (0 < cfg.step_size < math.inf, "algo.step_size", "> 0 and finite", cfg.step_size),
            one_of("algo.bc_loss", cfg.bc_loss, LOSS_TYPES),
            one_of("algo.weighting", cfg.weighting, WEIGHTINGS),
            one_of("algo.step_rule", cfg.step_rule, STEP_RULES),
            one_of("algo.cg_init", cfg.cg_init, CG_INITS),
            one_of("algo.cg_stop", cfg.cg_stop, CG_STOPS),
            one_of("algo.flat_advantages", cfg.flat_advantages, FLAT_ADVANTAGES),
            (0 < cfg.gamma <= 1 and 0 <= cfg.gae_lambda <= 1, "algo.gamma/gae_lambda",
             "gamma in (0, 1], gae_lambda in [0, 1]", (cfg.gamma, cfg.gae_lambda)),
            (cfg.lam0 >= 0 and 0 < cfg.lam1 <= 1, "algo.lam0/lam1", "lam0 >= 0, lam1 in (0, 1]", (cfg.lam0, cfg.lam1)),
            (cfg.init_log_std >= cfg.min_log_std, "algo.init_log_std",
             ">= algo.min_log_std (the floor of the policy's log std, else its first episodes are sampled below it)",
             (cfg.init_log_std, cfg.min_log_std)),
            (cfg.bc_epochs >= 0, "algo.bc_epochs", ">= 0", cfg.bc_epochs),
            (cfg.rl or cfg.bc_epochs > 0, "algo.rl/bc_epochs", "rl=true or bc_epochs > 0 (else nothing is trained)",
             (cfg.rl, cfg.bc_epochs)),
            (cfg.bc_candidates >= 1 and (cfg.bc_candidates == 1 or cfg.bc_epochs > 0), "algo.bc_candidates",
             ">= 1, and 1 unless algo.bc_epochs > 0 (it picks among clones)", cfg.bc_candidates),
            (len(cfg.hidden_sizes) >= 1 and min(cfg.hidden_sizes) >= 1, "algo.hidden_sizes",
             "a non-empty list of sizes >= 1", cfg.hidden_sizes),
            (cfg.cg_iters >= 1 and cfg.damping >= 0, "algo.cg_iters/damping", "cg_iters >= 1, damping >= 0",
             (cfg.cg_iters, cfg.damping)),
            (min(cfg.bc_batch_size, cfg.value_batch_size, cfg.value_epochs) >= 1,
             "algo.bc_batch_size/value_batch_size/value_epochs", ">= 1 each",
             (cfg.bc_batch_size, cfg.value_batch_size, cfg.value_epochs)),
            (cfg.bc_lr > 0 and cfg.value_lr > 0 and cfg.value_weight_decay >= 0, "algo.bc_lr/value_lr/value_weight_decay",
             "learning rates > 0, weight decay >= 0", (cfg.bc_lr, cfg.value_lr, cfg.value_weight_decay)),
        ]

    def __init__(self, cfg: PolicyGradientConfig, env, demos: Optional[list[dict]] = None):
        self.cfg = cfg
        obs_dim, act_dim = env.task.obs_dim, env.task.act_dim
        if cfg.reads_demos() and not demos:
            raise ValueError(f"algo {cfg.name} needs demonstrations (bc_epochs={cfg.bc_epochs}, lam0={cfg.lam0}); "
                             "set demos.path")
        self.demos = demo_tensors(demos) if demos else None
        self.policy = GaussianMLP(obs_dim, act_dim, cfg.hidden_sizes, cfg.init_log_std, cfg.min_log_std)
        self.actor = make_actor(self.policy)
        self.value = ValueBaseline(obs_dim)
        self.value_fitter = ValueFitter(self.value, lr=cfg.value_lr, weight_decay=cfg.value_weight_decay,
                                        batch_size=cfg.value_batch_size, epochs=cfg.value_epochs)
        self.gae = GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=make_value_module(self.value),
                       average_gae=False)
        self.loss = DAPGLoss(self.actor, weighting=cfg.weighting, lam0=cfg.lam0, lam1=cfg.lam1)
        self.optimizer = NaturalGradient(self.policy.parameters(), step_size=cfg.step_size, damping=cfg.damping,
                                         cg_iters=cfg.cg_iters, step_rule=cfg.step_rule, cg_init=cfg.cg_init,
                                         cg_stop=cfg.cg_stop)
        self.iteration = 0  # RL updates made; update k + 1 weighs the demos with lam1^k (mjrl's iter_count)

    # -- behaviour cloning -----------------------------------------------------
    def pretrain(self, rollouts: Optional[Callable[[], EpisodeStats]] = None) -> dict:
        """BC on the demos (with the policy's normalisation set from them); metrics.

        With bc_candidates > 1, each further clone starts from a fresh initialisation
        (its minibatch order differs too), ``rollouts()`` scores each on one iteration's
        sampled episodes, and the one with the highest success rate, then mean return,
        is kept. What separates a sparse run that takes off from one that waits is
        whether its clone's sampled episodes ever succeed (docs/results.md).
        """
        if self.demos is None or self.cfg.bc_epochs == 0:
            return {}
        candidates = self.cfg.bc_candidates
        if candidates > 1 and rollouts is None:
            raise ValueError(f"algo.bc_candidates={candidates} needs rollouts to score the clones")
        obs, act = self.demos["observation"], self.demos["action"]
        set_normalisation_from_demos(self.policy, obs, act)
        clones = []  # (success rate, mean return, BC losses, policy state)
        for candidate in range(candidates):
            if candidate:
                self.policy.reset_parameters()
            losses = behaviour_cloning(self.policy, obs, act, epochs=self.cfg.bc_epochs,
                                       batch_size=self.cfg.bc_batch_size, lr=self.cfg.bc_lr, loss_type=self.cfg.bc_loss)
            stats = rollouts() if candidates > 1 else None
            score = (stats.success_rate, stats.mean_return) if stats is not None else (0.0, 0.0)
            clones.append((*score, losses, copy.deepcopy(self.policy.state_dict())))
        chosen = max(range(candidates), key=lambda i: clones[i][:2])
        success, mean_return, losses, state = clones[chosen]
        self.policy.load_state_dict(state)
        metrics = {"bc/loss_first_epoch": losses[0], "bc/loss_last_epoch": losses[-1]}
        if candidates > 1:
            metrics.update({"bc/chosen_candidate": chosen, "bc/chosen_success_rate": success,
                            "bc/chosen_return": mean_return,
                            **{f"bc/candidate{i}_success_rate": clone[0] for i, clone in enumerate(clones)},
                            **{f"bc/candidate{i}_return": clone[1] for i, clone in enumerate(clones)}})
        return metrics

    # -- one RL iteration ------------------------------------------------------
    def update(self, batch: TensorDictBase) -> dict:
        """One natural-gradient step on the (E, T) episodes in batch (with its "mask")."""
        self.iteration += 1
        mask = batch["mask"]
        with torch.no_grad():
            self.gae(batch)
            returns = reward2go(batch["next", "reward"], batch["next", "done"], self.cfg.gamma, time_dim=-2)
        rl = batch[mask].select("observation", "action", "advantage", "step_count")
        advantage = rl["advantage"][:, 0]
        rewards = batch["next", "reward"][mask]
        # every reward equal (a sparse reward never reached): the advantages are only the
        # baseline's fitting error, and whitening blows that noise up to unit scale;
        # flat_advantages="whiten" keeps them anyway, as mjrl does
        signal = bool(rewards.max() > rewards.min())
        if self.cfg.whiten_advantages:
            scaled = (advantage - advantage.mean()) / (advantage.std() + 1e-6)
        else:
            scaled = advantage
        keep = signal or self.cfg.flat_advantages == "whiten"
        rl["advantage"] = scaled if keep else torch.zeros_like(advantage)
        inputs = TensorDict(rl=rl.exclude("step_count"), iteration=torch.tensor(self.iteration - 1), batch_size=[])
        if self.demos is not None and self.cfg.lam0 > 0:
            inputs["demo"] = self.demos
        losses = self.loss(inputs)
        objective = -(losses["loss_pg"] + losses["loss_demo"])
        if self.cfg.cg_stop == "absolute" and "demo" in inputs.keys():
            # mjrl's DAPG scales every advantage by 1e-2 and its mean over RL and demo samples together by
            # (n_rl + n_demo) / n_rl: 1e-2 x DAPGLoss's sums over the RL samples' count. Its absolute CG test
            # sees that scale (the normalized step does not)
            objective = objective * 1e-2
        with torch.no_grad():
            old_loc, old_scale = (t.detach() for t in self.policy(rl["observation"]))

        def mean_kl():
            return gaussian_kl(old_loc, old_scale, *self.policy(rl["observation"]))

        step = self.optimizer.step(objective, mean_kl)
        if step["skipped"]:
            warnings.warn(f"iteration {self.iteration}: NPG update skipped ({step['reason']})", SkippedUpdate,
                          stacklevel=2)
        self.policy.clamp_log_std_()
        with torch.no_grad():
            kl = mean_kl().item()
        fit = self.value_fitter.fit(rl["observation"], rl["step_count"], returns[mask])
        return {
            "npg/loss_pg": losses["loss_pg"].item(), "npg/loss_demo": losses["loss_demo"].item(),
            "npg/demo_weight": float(losses["demo_weight"]), "npg/kl": kl, "npg/alpha": step["alpha"],
            "npg/predicted_kl": step["predicted_kl"], "npg/grad_norm": step["grad_norm"],
            "npg/step_norm": step["step_norm"], "npg/skipped": float(step["skipped"]),
            "npg/log_std_mean": self.policy.log_std.mean().item(),
            "npg/advantage_std": advantage.std().item(), "npg/rl_signal": float(signal),
            **{f"value/{k}": v for k, v in fit.items()},
        }

    # -- checkpoints -----------------------------------------------------------
    def policy_record(self) -> dict:
        return policy_record(self.policy)

    def state_dict(self) -> dict:
        return {"policy": self.policy.state_dict(), "value_fitter": self.value_fitter.state_dict(),  # and its net
                "iteration": self.iteration}

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.value_fitter.load_state_dict(state["value_fitter"])  # the value net too (older checkpoints: twice)
        self.iteration = state["iteration"]
