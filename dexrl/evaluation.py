"""Roll a policy out for a number of fresh, seeded episodes and score them."""

import torch
from torchrl.envs.utils import ExplorationType

from .collectors import EpisodeSampler, EpisodeStats, episode_stats
from .envs import AdroitEnv

MAX_EVAL_ENVS = 100  # simulations an evaluation steps at once by default


def eval_num_envs(episodes: int, num_envs: int = 0) -> int:
    """The simulations of an evaluation of `episodes` episodes (num_envs 0: the default). The episodes a
    seed gives depend on it, so every evaluation (training's, dexrl-eval's, a grid's) takes it from here."""
    return num_envs or min(episodes, MAX_EVAL_ENVS)


def evaluate(env: AdroitEnv, actor, episodes: int, stochastic: bool = False) -> EpisodeStats:
    """Episode stats of `episodes` episodes of a TorchRL actor (its deterministic mode unless stochastic).

    The env's generators are left settled (EpisodeSampler): the episodes of the next evaluation on this env
    (a training run's next one) follow from the seed and how many came before, not from how this policy's
    episodes ended (a dropped pen redraws).
    """
    mode = ExplorationType.RANDOM if stochastic else ExplorationType.DETERMINISTIC
    sampler = EpisodeSampler(env, actor, episodes, exploration=mode, settle=True)
    try:
        with torch.no_grad():
            return episode_stats(sampler.sample())
    finally:
        sampler.shutdown()
