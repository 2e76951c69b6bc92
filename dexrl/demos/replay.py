"""Replay recorded demonstrations' actions from their initial states.

How a user checks that a data set matches this environment: if the replayed
returns equal the recorded ones, the demos were recorded in (a simulation equal
to) this env, with this reward.
"""

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase

from ..envs import AdroitEnv, make_env


@dataclass(frozen=True)
class ReplayResult:
    recorded: np.ndarray  # (D,) recorded returns
    replayed: np.ndarray  # (D,) returns of the replayed actions
    goal_steps: np.ndarray  # (D,) steps at which the goal held in the replay
    success: np.ndarray  # (D,) bool: the task's success criterion on the replay

    @property
    def ratios(self) -> np.ndarray:
        """replayed / recorded: inf or nan where a recorded return is 0."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.replayed / self.recorded

    @property
    def median_ratio(self) -> float:
        return float(np.median(self.ratios))


def reset_to_demo_states(env: AdroitEnv, demos: list[dict]) -> TensorDictBase:
    """env, one simulation per demo, reset to each demo's recorded initial state (qpos, qvel, task fields)."""
    states = [d["init_state_dict"] for d in demos]
    fields = {k: np.stack([s[k] for s in states]) for k in env.task.state_fields if k in states[0]}
    return env.reset_to_state(np.stack([s["qpos"] for s in states]), np.stack([s["qvel"] for s in states]), **fields)


def replay_demos(task: str, demos: list[dict], skip: int = 0, threads: int = 0) -> ReplayResult:
    """All demos at once, one simulation each (on `threads` MuJoCo threads, 0: all cores); returns summed
    from step `skip` on."""
    env = make_env(task, num_envs=len(demos), reward="shaped", seed=0, threads=threads)
    lengths = np.array([len(d["actions"]) for d in demos])
    td = reset_to_demo_states(env, demos)
    actions = np.zeros((lengths.max(), len(demos), env.task.act_dim), np.float32)
    for i, d in enumerate(demos):
        actions[: lengths[i], i] = d["actions"]
    rewards = np.zeros((lengths.max(), len(demos)))
    goals = np.zeros((lengths.max(), len(demos)), bool)
    for t in range(lengths.max()):  # stepped past the horizon: a demo runs to its own length
        td = env.step(td.set("action", torch.from_numpy(actions[t])))["next"]
        rewards[t] = td["reward"][:, 0].numpy()
        goals[t] = td["goal_achieved"][:, 0].numpy()
    steps = np.arange(lengths.max())[:, None]
    keep = (steps >= skip) & (steps < lengths[None])
    replayed = (rewards * keep).sum(0)
    recorded = np.array([np.asarray(d["rewards"])[skip:].sum() for d in demos])
    goal_steps = (goals & (steps < lengths[None])).sum(0)
    return ReplayResult(recorded, replayed, goal_steps, goal_steps > env.task.success_steps)
