"""Algorithms, by the type of their config.

An agent gives the experiment loop what it needs and nothing of how it learns:
  actor            TorchRL actor that samples (RANDOM mode) and evaluates (DETERMINISTIC mode)
  pretrain(rollouts)  work before the first iteration (e.g. BC on the demos) -> metrics; rollouts()
                   samples one iteration's episodes of the current actor, for an agent that scores
                   what it pretrained (their env steps count in the run's)
  observe(episodes)  (optional, off-policy agents) learn from each round of num_envs episodes as soon
                   as it is sampled, before the next round
  update(batch)    one iteration on that iteration's (E, T) episodes with their "mask" -> metrics
  policy_record()  the policy, as dexrl-eval loads it
  state_dict() / load_state_dict()   everything needed to continue exactly
  checks(cfg, task)  (static) (ok, key, expected, got) for each of the family's config values
Agents are built from their config, the run's env (its sizes, task and reward) and the demos;
whether they read demos, the config says (reads_demos()).
"""

from ..baselines import DDPGAgent
from ..config import DDPGConfig, PolicyGradientConfig, finite_checks, memory_check, mlp_memory
from .npg import PolicyGradientAgent

AGENTS = {PolicyGradientConfig: PolicyGradientAgent, DDPGConfig: DDPGAgent}


def _agent_class(cfg):
    try:
        return AGENTS[type(cfg)]
    except KeyError:
        raise ValueError(f"no algorithm for config {type(cfg).__name__}; known: "
                         f"{', '.join(c.__name__ for c in AGENTS)}") from None


def algorithm_checks(cfg, task) -> list[tuple]:
    """refuse_bad_values' checks of an algo config for a task (its TaskSpec: the sizes of its networks' inputs
    and outputs): the family's own, then each float finite and the networks within memory."""
    # a critic's inputs and a policy's outputs: no smaller than either network
    networks = mlp_memory(cfg.hidden_sizes, task.obs_dim + task.act_dim, task.act_dim)
    return [*_agent_class(cfg).checks(cfg, task), *finite_checks("algo", cfg),
            memory_check("algo.hidden_sizes", cfg.hidden_sizes, networks)]


def build_agent(cfg, env, demos=None):
    return _agent_class(cfg)(cfg, env, demos)


__all__ = ["AGENTS", "algorithm_checks", "build_agent", "DDPGAgent", "PolicyGradientAgent"]
