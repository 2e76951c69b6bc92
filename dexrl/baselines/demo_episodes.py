"""Demonstrations as env episodes: their actions replayed from their recorded initial states.

DDPGfD learns a Q function from the demo transitions, so they need the run's
reward (sparse for the paper's DDPGfD, while the files record the shaped one)
and next states that follow this env's dynamics. Replaying the recorded
actions gives both; on door the replays match the recordings closely (25
human demos: goal steps within one or two of the recorded observations' on
every demo; the recordings' first ~30 steps start from an arm offset that the
stored initial state lacks, see docs/results.md). Each demo runs to its own
length, past the task's horizon, and ends done (truncated) at its last step or
terminated where the task terminates (a dropped pen). Actions are clipped to
[-1, 1], which is what the env applies anyway, so that they lie in the range
of DDPG's tanh actor.
"""

import torch
from tensordict import TensorDict

from ..collectors import first_episode_mask
from ..demos import check_replayable
from ..demos.replay import reset_to_demo_states
from ..envs import make_env

__all__ = ["replay_demo_episodes"]


def replay_demo_episodes(task: str, reward: str, demos: list[dict], threads: int = 1) -> TensorDict:
    """A (D, T_max) TensorDict like the episode sampler's (observation, action, "next", "mask")."""
    check_replayable(demos, f"the {task} demonstrations")
    env = make_env(task, num_envs=len(demos), reward=reward, seed=0, threads=threads)
    td = reset_to_demo_states(env, demos)
    lengths = torch.tensor([len(d["actions"]) for d in demos])
    steps = int(lengths.max())
    actions = torch.zeros(len(demos), steps, env.task.act_dim)
    for i, d in enumerate(demos):
        actions[i, : lengths[i]] = torch.as_tensor(d["actions"], dtype=torch.float32).clamp(-1.0, 1.0)
    obs, next_obs, rewards, terminated = [], [], [], []
    for t in range(steps):
        obs.append(td["observation"])
        td = env.step(td.set("action", actions[:, t]))["next"]
        next_obs.append(td["observation"])
        rewards.append(td["reward"])
        terminated.append(td["terminated"])
    terminated = torch.stack(terminated, 1)
    done = terminated | (torch.arange(steps) == (lengths - 1).unsqueeze(1)).unsqueeze(-1)
    return TensorDict(
        observation=torch.stack(obs, 1), action=actions,
        next=TensorDict(observation=torch.stack(next_obs, 1), reward=torch.stack(rewards, 1), done=done,
                        terminated=terminated, batch_size=[len(demos), steps]),
        mask=first_episode_mask(done[..., 0]), batch_size=[len(demos), steps],
    )
