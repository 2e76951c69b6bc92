"""Roll a policy out for a number of fresh, seeded episodes and score them."""

import torch
from torchrl.envs.utils import ExplorationType

from .collectors import EpisodeSampler, EpisodeStats, episode_stats
from .envs import AdroitEnv


def evaluate(env: AdroitEnv, actor, episodes: int, stochastic: bool = False) -> EpisodeStats:
    """Episode stats of `episodes` episodes of a TorchRL actor (its deterministic mode unless stochastic)."""
    mode = ExplorationType.RANDOM if stochastic else ExplorationType.DETERMINISTIC
    sampler = EpisodeSampler(env, actor, episodes, exploration=mode)
    try:
        with torch.no_grad():
            return episode_stats(sampler.sample())
    finally:
        sampler.shutdown()
