"""Replay recorded demonstrations' actions from their initial states.

How a user checks that a data set matches this environment: if the replayed
returns equal the recorded ones, the demos were recorded in (a simulation equal
to) this env, with this reward.
"""

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from ..envs import TASKS, AdroitEnv, make_env
from . import check_replayable


@dataclass(frozen=True)
class ReplayResult:
    recorded: np.ndarray  # (D,) recorded returns
    replayed: np.ndarray  # (D,) returns of the replayed actions
    goal_steps: np.ndarray  # (D,) steps at which the goal held in the replay, over the whole demo
    success: np.ndarray  # (D,) bool: the task's success criterion on the whole replayed demo
    horizon_success: np.ndarray  # (D,) bool: the criterion on its first horizon steps, what an env episode scores

    @property
    def ratios(self) -> np.ndarray:
        """replayed / recorded: inf or nan where a recorded return is 0."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.replayed / self.recorded

    @property
    def median_ratio(self) -> float:
        return float(np.median(self.ratios))


def reset_to_demo_states(env: AdroitEnv, demos: list[dict]) -> TensorDictBase:
    """env, one simulation per demo, reset to each demo's recorded initial state (qpos, qvel, task fields;
    demos that check_replayable passed)."""
    states = [d["init_state_dict"] for d in demos]
    fields = {k: np.stack([s[k] for s in states]) for k in env.task.state_fields}
    return env.reset_to_state(np.stack([s["qpos"] for s in states]), np.stack([s["qvel"] for s in states]), **fields)


def replay_actions(task: str, demos: list[dict], reward: str = "shaped", source: str = "the demonstrations",
                   **env_options) -> TensorDict:
    """Each demo's actions replayed from its recorded initial state, one simulation per demo.

    A (D, T_max) TensorDict of observation, action and "next" (observation, reward, done,
    terminated, goal_achieved), in an env built with make_env's env_options (threads: MuJoCo
    threads, default all cores; the object's scales, drawn per demo). Each demo runs
    to its own length, past the task's horizon, and is done (truncated) at its last step or
    terminated where the task terminates (a dropped pen); the steps after a shorter demo's
    end hold zero actions. Actions are clipped to [-1, 1], which is what the env applies.
    """
    check_replayable(demos, source, task)  # before one simulation per demo is built
    env = make_env(task, num_envs=len(demos), reward=reward, seed=0, **env_options)
    td = reset_to_demo_states(env, demos)
    lengths = torch.tensor([len(d["actions"]) for d in demos])
    steps = int(lengths.max())
    actions = torch.zeros(len(demos), steps, env.task.act_dim)
    for i, d in enumerate(demos):
        actions[i, : lengths[i]] = torch.as_tensor(np.asarray(d["actions"]), dtype=torch.float32).clamp(-1.0, 1.0)
    obs, after = [], []
    for t in range(steps):
        obs.append(td["observation"])
        td = env.step(td.set("action", actions[:, t]))["next"]
        after.append(td.select("observation", "reward", "terminated", "goal_achieved"))
    after = torch.stack(after, 1)
    last = (torch.arange(steps) == (lengths - 1).unsqueeze(1)).unsqueeze(-1)
    after["done"] = after["terminated"] | last
    return TensorDict(observation=torch.stack(obs, 1), action=actions, next=after, batch_size=[len(demos), steps])


def replay_demos(task: str, demos: list[dict], skip: int = 0, source: str = "the demonstrations",
                 **env_options) -> ReplayResult:
    """Every demo's shaped return replayed (see replay_actions) against its recorded one, both summed from
    step `skip` on."""
    lengths = np.array([len(d["actions"]) for d in demos])
    is_int = isinstance(skip, (int, np.integer)) and not isinstance(skip, bool)
    if not (is_int and skip >= 0):
        raise ValueError(f"skip must be >= 0 (leading steps left out of both returns), got {skip!r}")
    if len(lengths) and skip >= lengths.min():
        raise ValueError(f"skip must be below the shortest demo's length, {lengths.min()}, got {skip!r}")
    replay = replay_actions(task, demos, "shaped", source, **env_options)["next"]
    steps = np.arange(replay.shape[1])[None]
    within = steps < lengths[:, None]
    replayed = (replay["reward"][..., 0].double().numpy() * (within & (steps >= skip))).sum(1)
    recorded = np.array([np.asarray(d["rewards"])[skip:].sum() for d in demos])
    goal = replay["goal_achieved"][..., 0].numpy() & within
    spec = TASKS[task]
    goal_steps, in_horizon = goal.sum(1), goal[:, :spec.horizon].sum(1)
    return ReplayResult(recorded, replayed, goal_steps, goal_steps > spec.success_steps,
                        in_horizon > spec.success_steps)
