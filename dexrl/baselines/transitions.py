"""Whole episodes to replay transitions, with DDPGfD's n-step targets computed while the episode is whole.

torchrl's MultiStep shifts the next observation n steps ahead but leaves
("next", "terminated") at the first step's value, so a step whose n-step window
reaches a termination (a dropped pen) would be bootstrapped from the terminal
state. Here the window stops at the episode's end and carries that step's
flags: the n-step target is

    R = Σ_{i<k} γ^i r_{t+i} + γ^k (1 - terminated_{t+k-1}) Q'(s_{t+k}),  k = min(n, steps to the end)

which torchrl's TD(0) estimator computes from ("nstep", "reward"),
("nstep", "terminated") and the step count k (its "steps_to_next_obs").
A time-limit end (truncated, not terminated) is bootstrapped, as in 1-step.
"""

import torch
from tensordict import TensorDict, TensorDictBase

__all__ = ["nstep_window", "episode_transitions"]


def nstep_window(reward: torch.Tensor, done: torch.Tensor, gamma: float, n: int):
    """(E, T) rewards and done flags -> the n-step discounted reward and the window's last step and length.

    The window from t covers t .. t+k-1, ending early at the first done (or at T).
    Returns (reward_sum, last, k), each (E, T).
    """
    E, T = reward.shape
    t = torch.arange(T).expand(E, T)
    total = torch.zeros_like(reward)
    last = t.clone()
    k = torch.zeros_like(t)
    open_ = torch.ones_like(done)  # the window still runs at offset i
    for i in range(n):
        j = t + i
        open_ = open_ & (j < T)
        jc = j.clamp(max=T - 1)
        total = total + torch.where(open_, gamma**i * reward.gather(1, jc), 0.0)
        last = torch.where(open_, jc, last)
        k = k + open_.long()
        open_ = open_ & ~done.gather(1, jc)
    return total, last, k


def episode_transitions(episodes: TensorDictBase, gamma: float, n_step: int, is_demo: bool) -> TensorDict:
    """The valid ("mask") steps of (E, T) episodes as [N] transitions for the replay memory.

    Each holds observation, action, ("next": observation, reward, done, terminated),
    is_demo, and with n_step > 1 ("nstep": observation, reward, done, terminated, steps).
    """
    mask = episodes["mask"]
    nxt = episodes["next"]
    out = TensorDict(
        observation=episodes["observation"], action=episodes["action"],
        next=nxt.select("observation", "reward", "done", "terminated"),
        is_demo=torch.full(mask.shape, is_demo), batch_size=mask.shape,
    )
    if n_step > 1:
        reward, done = nxt["reward"][..., 0], nxt["done"][..., 0]
        total, last, k = nstep_window(reward, done, gamma, n_step)
        at_last = lambda x: x.gather(1, last.view(*last.shape, *[1] * (x.ndim - 2)).expand_as(x))  # noqa: E731
        out["nstep"] = TensorDict(
            observation=at_last(nxt["observation"]), reward=total.unsqueeze(-1), done=at_last(nxt["done"]),
            terminated=at_last(nxt["terminated"]), steps=k.unsqueeze(-1), batch_size=mask.shape,
        )
    return out[mask]
