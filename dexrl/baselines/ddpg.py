"""DDPG and DDPGfD as one off-policy agent in the shared experiment loop.

Each iteration the loop samples `trajectories_per_iter` episodes with the
noisy actor (the same unit as NPG's iterations), in rounds of `num_envs`
episodes; after each round, observe() adds its valid steps to the replay
memory and makes update_to_data gradient steps per new transition (the
fraction carried to the next round, and all of them while the memory holds
less than a batch), so collection and learning alternate
once per round: once per iteration with num_envs = trajectories_per_iter.
A gradient step: a batch from the memory, DDPGfDLoss, one Adam step each
for actor and critic, the soft target update, and with prioritized replay
the batch's priorities set from its TD errors. DDPGfD's demonstrations are replayed in
the env with the run's reward and written first into the memory, where
they stay; pretrain() can train on them alone before any interaction.
"""

import time
import warnings
from typing import Optional

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Bounded
from torchrl.modules import Actor, AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, ValueOperator
from torchrl.objectives import SoftUpdate

from ..config import DDPGConfig, memory_check, one_of
from ..envs import AdroitEnv
from ..policies import DeterministicMLP, policy_record
from ..skipped_update import SkippedUpdate
from .critic import QCritic
from .demo_episodes import replay_demo_episodes
from .loss import DDPGfDLoss
from .replay import ReplayMemory
from .transitions import episode_transitions

NOISES = ("ou", "gaussian")
PER_WEIGHTS = ("mean", "normalised")
LOGGED = ("loss_actor", "loss_value", "loss_value_nstep", "loss_l2_actor", "loss_l2_value")


def exploration(cfg: DDPGConfig, act_dim: int) -> TensorDictModule:
    """Noise added to the action in RANDOM exploration mode only (sampling, not evaluation), clipped to [-1, 1]."""
    spec = Bounded(-1.0, 1.0, shape=(act_dim,))
    if cfg.noise == "gaussian":
        return AdditiveGaussianModule(spec, sigma_init=cfg.noise_sigma, sigma_end=cfg.noise_sigma)
    # the OU process restarts where an episode starts (the env's step_count is 0)
    is_init = TensorDictModule(lambda step_count: step_count == 0, in_keys=["step_count"], out_keys=["is_init"])
    return TensorDictSequential(is_init, OrnsteinUhlenbeckProcessModule(spec, eps_init=1.0, eps_end=1.0,
                                                                        theta=cfg.ou_theta, sigma=cfg.noise_sigma,
                                                                        dt=cfg.ou_dt))


class DDPGAgent:
    """Deterministic actor, Q critic, their targets, and the replay memory."""

    @staticmethod
    def checks(cfg: DDPGConfig, task) -> list[tuple]:
        """(ok, key, expected, got) for each value of the family."""
        # a stored transition: float32 observation, action and next observation (and the n-step one)
        transition = 4 * ((3 if cfg.nstep_weight > 0 else 2) * task.obs_dim + task.act_dim)
        return [
            memory_check("algo.buffer_size", cfg.buffer_size, cfg.buffer_size * transition),
            (bool(cfg.hidden_sizes) and all(h >= 1 for h in cfg.hidden_sizes), "algo.hidden_sizes",
             "a non-empty list of sizes >= 1", cfg.hidden_sizes),
            (cfg.actor_lr > 0 and cfg.critic_lr > 0, "algo.actor_lr/critic_lr", "> 0", (cfg.actor_lr, cfg.critic_lr)),
            (0 < cfg.gamma <= 1, "algo.gamma", "in (0, 1]", cfg.gamma),
            (0 < cfg.tau <= 1, "algo.tau", "in (0, 1]", cfg.tau),
            (cfg.batch_size >= 1, "algo.batch_size", ">= 1", cfg.batch_size),
            (cfg.buffer_size >= cfg.batch_size, "algo.buffer_size", ">= algo.batch_size", cfg.buffer_size),
            (cfg.update_to_data >= 0, "algo.update_to_data", ">= 0", cfg.update_to_data),
            one_of("algo.noise", cfg.noise, NOISES),
            (cfg.noise_sigma >= 0 and cfg.ou_theta >= 0, "algo.noise_sigma/ou_theta", ">= 0",
             (cfg.noise_sigma, cfg.ou_theta)),
            (cfg.ou_dt > 0, "algo.ou_dt", "> 0", cfg.ou_dt),
            one_of("algo.per_weights", cfg.per_weights, PER_WEIGHTS),
            (cfg.actor_l2 >= 0 and cfg.critic_l2 >= 0, "algo.actor_l2/critic_l2", ">= 0", (cfg.actor_l2, cfg.critic_l2)),
            (cfg.per_alpha >= 0 and 0 <= cfg.per_beta <= 1, "algo.per_alpha/per_beta",
             "per_alpha >= 0, per_beta in [0, 1]", (cfg.per_alpha, cfg.per_beta)),
            (cfg.per_eps > 0, "algo.per_eps", "> 0", cfg.per_eps),
            (cfg.demo_bonus >= 0, "algo.demo_bonus", ">= 0", cfg.demo_bonus),
            (cfg.n_step >= 1 and (cfg.n_step == 1 or cfg.nstep_weight > 0), "algo.n_step",
             ">= 1, and 1 unless algo.nstep_weight > 0 (the n-step term's weight)", cfg.n_step),
            (cfg.nstep_weight >= 0 and (cfg.nstep_weight == 0 or cfg.n_step > 1), "algo.nstep_weight",
             ">= 0, and 0 unless algo.n_step > 1", cfg.nstep_weight),
            (cfg.pretrain_steps >= 0 and (cfg.pretrain_steps == 0 or cfg.demos_in_buffer), "algo.pretrain_steps",
             ">= 0, and 0 unless algo.demos_in_buffer", cfg.pretrain_steps),
            ((cfg.rl and cfg.update_to_data > 0) or cfg.pretrain_steps > 0, "algo.rl/update_to_data/pretrain_steps",
             "rl=true with update_to_data > 0, or pretrain_steps > 0 (else nothing is trained)",
             (cfg.rl, cfg.update_to_data, cfg.pretrain_steps)),
        ]

    def __init__(self, cfg: DDPGConfig, env: AdroitEnv, demos: Optional[list[dict]] = None):
        self.cfg = cfg
        if cfg.reads_demos() and not demos:
            raise ValueError(f"algo {cfg.name} keeps demonstrations in its replay buffer; set demos.path")
        obs_dim, act_dim = env.task.obs_dim, env.task.act_dim
        self.policy = DeterministicMLP(obs_dim, act_dim, cfg.hidden_sizes)
        self.critic = QCritic(obs_dim, act_dim, cfg.hidden_sizes)
        deterministic = Actor(self.policy, in_keys=["observation"], out_keys=["action"])
        self.actor = TensorDictSequential(deterministic, exploration(cfg, act_dim))
        self.loss = DDPGfDLoss(deterministic, ValueOperator(self.critic, in_keys=["observation", "action"]),
                               gamma=cfg.gamma, nstep_weight=cfg.nstep_weight, actor_l2=cfg.actor_l2,
                               critic_l2=cfg.critic_l2, l2_biases=cfg.l2_biases,
                               weights_mean=cfg.per_weights == "mean")
        self.target_update = SoftUpdate(self.loss, tau=cfg.tau)
        self.actor_optimizer = torch.optim.Adam(self.policy.parameters(), lr=cfg.actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        demo_transitions = None
        if cfg.demos_in_buffer:
            episodes = replay_demo_episodes(env.task_name, env.reward_type, demos, **env.options)
            demo_transitions = self._transitions(episodes, is_demo=True)
        self.memory = ReplayMemory(cfg.buffer_size, cfg.batch_size, demo_transitions, prioritized=cfg.prioritized,
                                   alpha=cfg.per_alpha, beta=cfg.per_beta, eps=cfg.per_eps,
                                   demo_bonus=cfg.demo_bonus)
        self.updates_owed = 0.0  # fractional gradient steps carried to the next round
        self.gradient_steps = 0
        self._rounds: list[tuple[list[dict], int, float]] = []  # this iteration's observed rounds, until update()

    def _transitions(self, episodes: TensorDictBase, is_demo: bool) -> TensorDictBase:
        return episode_transitions(episodes, self.cfg.gamma, self.cfg.n_step if self.cfg.nstep_weight > 0 else 1,
                                   is_demo)

    # -- gradient steps --------------------------------------------------------
    def _gradient_step(self) -> Optional[dict]:
        """One step on one batch; None (and no change) if a loss or gradient is not finite."""
        batch = self.memory.sample()
        losses = self.loss(batch)
        critic_loss = losses["loss_value"] + losses["loss_value_nstep"] + losses["loss_l2_value"]
        actor_loss = losses["loss_actor"] + losses["loss_l2_actor"]
        self.actor_optimizer.zero_grad(set_to_none=True)
        self.critic_optimizer.zero_grad(set_to_none=True)
        (critic_loss + actor_loss).backward()
        norms = [torch.nn.utils.clip_grad_norm_(net.parameters(), float("inf")) for net in (self.policy, self.critic)]
        if not all(torch.isfinite(x) for x in (critic_loss, actor_loss, *norms)):
            return None
        self.actor_optimizer.step()
        self.critic_optimizer.step()
        self.target_update.step()
        if self.cfg.prioritized:
            self.memory.update_priority(batch, losses["td_error"])
        self.gradient_steps += 1
        return {**{k: losses[k].item() for k in LOGGED}, "q": losses["pred_value"].mean().item(),
                "td_error": losses["td_error"].mean().item(), "demo_fraction": batch["is_demo"].float().mean().item()}

    def _train(self, steps: int) -> tuple[list[dict], int, float]:
        """steps gradient steps: the results of those made, how many were skipped, the seconds taken."""
        start, done, skipped = time.perf_counter(), [], 0
        for _ in range(steps):
            result = self._gradient_step()
            if result is None:
                skipped += 1
            else:
                done.append(result)
        if skipped:
            warnings.warn(f"{skipped} of {steps} DDPG gradient steps skipped (non-finite loss or gradient)",
                          SkippedUpdate, stacklevel=2)
        return done, skipped, time.perf_counter() - start

    def _metrics(self, name: str, runs: list[tuple[list[dict], int, float]]) -> dict:
        """The mean losses of the steps made in runs as name/..., their count and speed as time/name_..."""
        done = [r for results, _, _ in runs for r in results]
        skipped, seconds = sum(r[1] for r in runs), sum(r[2] for r in runs)
        metrics = {f"{name}/{k}": sum(r[k] for r in done) / len(done) for k in (done[0] if done else {})}
        return {**metrics, f"{name}/gradient_steps": float(len(done)), f"{name}/skipped": float(skipped),
                f"{name}/buffer_size": float(len(self.memory)), f"time/{name}_s": seconds,
                f"time/{name}_gradient_steps_per_s": len(done) / seconds if done else 0.0}

    # -- the agent interface ---------------------------------------------------
    def pretrain(self, rollouts=None) -> dict:
        """pretrain_steps gradient steps on the demonstrations alone (rollouts: unused)."""
        if not self.cfg.pretrain_steps:
            return {}
        return self._metrics("pretrain", [self._train(self.cfg.pretrain_steps)])

    def observe(self, episodes: TensorDictBase) -> None:
        """Store one round's valid transitions, then make update_to_data gradient steps per new one, so that
        the actor that collects the next round of the iteration has learnt from this one."""
        new = self._transitions(episodes, is_demo=False)
        self.memory.extend(new)
        owed = self.updates_owed + self.cfg.update_to_data * len(new)
        steps = int(owed) if len(self.memory) >= self.cfg.batch_size else 0
        self.updates_owed = owed - steps
        self._rounds.append(self._train(steps))

    def update(self, batch: TensorDictBase) -> dict:
        """The iteration's metrics; its episodes are learnt from here unless observe() saw them round by round."""
        if not self._rounds:
            self.observe(batch)
        rounds, self._rounds = self._rounds, []
        return self._metrics("ddpg", rounds)

    def policy_record(self) -> dict:
        return policy_record(self.policy)

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(), "memory": self.memory.state_dict(),
                "updates_owed": self.updates_owed, "gradient_steps": self.gradient_steps}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.memory.load_state_dict(state["memory"])
        self.updates_owed, self.gradient_steps = state["updates_owed"], state["gradient_steps"]
