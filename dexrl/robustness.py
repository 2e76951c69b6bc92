"""A policy's success over a grid of the manipulated object's mass and size scalings.

Every cell is a fresh env with the same seed: each cell's episodes start from the
same initial states, and only the object differs (with stochastic=True, the
action noise is drawn afresh from torch seeded with the seed in every cell too).
"""

import torch

from .envs import make_env
from .evaluation import eval_num_envs, evaluate


def robustness_grid(task: str, actor, masses: list[float], sizes: list[float], episodes: int, seed: int = 0,
                    reward: str = "shaped", threads: int = 0, num_envs: int = 0,
                    stochastic: bool = False) -> list[dict]:
    """One dict per mass x size cell: mass_scale, size_scale, success_rate, mean_return, episodes."""
    if not masses or not sizes:
        raise ValueError(f"a robustness grid needs at least one mass and one size scale, got {masses} and {sizes}")
    cells = []
    for mass in masses:
        for size in sizes:
            env = make_env(task, eval_num_envs(episodes, num_envs), reward, seed=seed, threads=threads,
                           mass_scale=float(mass), size_scale=float(size))
            torch.manual_seed(seed)
            stats = evaluate(env, actor, episodes, stochastic=stochastic)
            cells.append({"mass_scale": float(mass), "size_scale": float(size), "success_rate": stats.success_rate,
                          "mean_return": stats.mean_return, "episodes": episodes})
    return cells
