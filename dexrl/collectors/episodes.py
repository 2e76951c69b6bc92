"""Whole-episode sampling from the batched env through torchrl's Collector.

Every Collector batch starts from a fresh reset of all num_envs simulations and
runs one horizon, so each row holds one complete episode from its first step
(an episode that ends early, like a dropped pen, is followed by the start of
another, which is masked out). Nothing carries over between batches: the
sampler's only state is the env's and torch's generators, which makes a
resumed run continue exactly.

A masked-out successor that ends too (a pen dropped twice in one round) makes
one more reset, and so one more draw from that simulation's generator; so that
the starts of a call's later rounds do not follow from how the policy's
episodes ended, each round after the first starts where the one before would
have left the generators without that: two resets on from its own start (its
start, and its end's partial reset). Two policies sampled from fresh envs of
one seed thus start the same episodes. After a call the generators stay where
its last round left them, so that training runs (one round per call by
default) reproduce as recorded before this rule; with settle=True (evaluations)
they end where one more round would start, so that the next call's episodes
do not follow from this call's policy either.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Optional

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from ..envs import AdroitEnv


@dataclass(frozen=True)
class EpisodeStats:
    """Per-episode results read from the step outputs: no second pass over the sim."""

    success: torch.Tensor  # bool (E,)
    returns: torch.Tensor  # float (E,)
    lengths: torch.Tensor  # int (E,)
    goal_steps: torch.Tensor  # int (E,)

    @property
    def success_rate(self) -> float:
        # an exact fraction: float32's 180/200 is 0.89999998, which would miss the 0.9 goal
        return int(self.success.sum()) / self.success.numel()

    @property
    def mean_return(self) -> float:
        return self.returns.mean().item()

    def as_records(self) -> list[dict]:
        return [
            {"episode": i, "success": bool(s), "return": float(r), "length": int(n), "goal_steps": int(g)}
            for i, (s, r, n, g) in enumerate(zip(self.success, self.returns, self.lengths, self.goal_steps))
        ]


def first_episode_mask(done: torch.Tensor) -> torch.Tensor:
    """(E, T) bool: steps up to and including each row's first done."""
    before = torch.cumsum(done.long(), dim=1) - done.long()
    return before == 0


def episode_stats(batch: TensorDictBase) -> EpisodeStats:
    """Stats of the (E, T) episodes in batch, which carries a "mask" of valid steps."""
    mask = batch["mask"]
    nxt = batch["next"]
    last = mask.sum(1) - 1
    rows = torch.arange(mask.shape[0])
    return EpisodeStats(
        success=nxt["success"][rows, last, 0],
        returns=(nxt["reward"][..., 0] * mask).sum(1),
        lengths=last + 1,
        goal_steps=nxt["goal_steps"][rows, last, 0],
    )


class EpisodeSampler:
    """Exactly `episodes` complete episodes per call, in ceil(episodes / num_envs) rounds."""

    def __init__(self, env: AdroitEnv, policy, episodes: int,
                 exploration: ExplorationType = ExplorationType.RANDOM, settle: bool = False):
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        self.env, self.episodes, self.settle = env, episodes, settle
        self.rounds = math.ceil(episodes / env.num_envs)
        fresh = env.rng_state()  # the Collector resets the env once when built, and its first batch again
        self.collector = Collector(
            env, policy, frames_per_batch=env.num_envs * env.horizon, total_frames=-1,
            reset_at_each_iter=True, exploration_type=exploration, track_traj_ids=False,
            auto_register_policy_transforms=False,
        )
        env.set_rng_state(fresh)  # so the first batch starts from the env's first draw, as a plain reset would
        self._batches = iter(self.collector)

    @property
    def env_steps_per_call(self) -> int:
        """Simulated steps per call, padding after early ends included."""
        return self.rounds * self.env.num_envs * self.env.horizon

    def sample(self, each_round: Optional[Callable[[TensorDictBase], None]] = None) -> TensorDictBase:
        """A (episodes, horizon) TensorDict with a "mask" of the episodes' steps.

        each_round, if given, gets each round's episodes (with their mask) as soon as
        they are collected, before the next round starts: an off-policy learner's
        updates then reach the actor that collects the next round.
        """
        rounds = []
        start = self.env.rng_state()
        for k in range(self.rounds):
            if k:
                self._to_round(start, k)
            episodes = next(self._batches)[: self.episodes - k * self.env.num_envs]
            episodes["mask"] = first_episode_mask(episodes["next", "done"][..., 0])
            rounds.append(episodes)
            if each_round is not None:
                each_round(episodes)
        if self.settle:
            self._to_round(start, self.rounds)
        return torch.cat(rounds, 0)

    def _to_round(self, start: list[dict], k: int) -> None:
        """The generators where round k starts: two reset draws per round on from the call's start (its
        start and its end's reset), however the rounds before ended (module docstring)."""
        self.env.set_rng_state(start)
        self.env.skip_reset_draws(2 * k)

    def shutdown(self) -> None:
        self.collector.shutdown()
