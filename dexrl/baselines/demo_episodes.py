"""Demonstrations as env episodes: their actions replayed from their recorded initial states.

DDPGfD learns a Q function from the demo transitions, so they need the run's
reward (sparse for the paper's DDPGfD, while the files record the shaped one)
and next states that follow this env's dynamics. Replaying the recorded
actions gives both; on door the replays match the recordings closely (25
human demos: goal steps within one or two of the recorded observations' on
every demo; the recordings' first ~30 steps start from an arm offset that the
stored initial state lacks, see docs/results.md). The replay
(dexrl.demos.replay.replay_actions) clips the actions to [-1, 1], so that they
lie in the range of DDPG's tanh actor.
"""

from tensordict import TensorDict

from ..collectors import first_episode_mask
from ..demos.replay import replay_actions

__all__ = ["replay_demo_episodes"]


def replay_demo_episodes(task: str, reward: str, demos: list[dict], **env_options) -> TensorDict:
    """A (D, T_max) TensorDict like the episode sampler's (observation, action, "next", "mask"), replayed in
    an env built with env_options (the run env's: its object scales and MuJoCo threads)."""
    episodes = replay_actions(task, demos, reward, f"the {task} demonstrations", **env_options)
    episodes["next"] = episodes["next"].exclude("goal_achieved")
    episodes["mask"] = first_episode_mask(episodes["next", "done"][..., 0])
    return episodes
