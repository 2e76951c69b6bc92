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

    The env's generators end two reset draws per round on from where the evaluation started, as if no
    episode had ended early: so that the episodes of the next evaluation on this env (a training run's
    next one) follow from the seed and how many came before, not from how this policy's episodes ended
    (a dropped pen redraws). Without early ends this is where the rounds leave them anyway.
    """
    mode = ExplorationType.RANDOM if stochastic else ExplorationType.DETERMINISTIC
    start = env.rng_state()
    sampler = EpisodeSampler(env, actor, episodes, exploration=mode)
    try:
        with torch.no_grad():
            stats = episode_stats(sampler.sample())
    finally:
        sampler.shutdown()
    env.set_rng_state(start)
    env.skip_reset_draws(2 * sampler.rounds)
    return stats
