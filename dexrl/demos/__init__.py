"""Demonstrations: readers, replay check (and, later, writers and expert generation)."""

from pathlib import Path

from ..envs import TASKS, check_task
from .hand_dapg import load_hand_dapg_demos


def load_demos(path, task: str) -> list[dict]:
    """Demos from a file, refused unless their sizes fit the task's observations and actions."""
    task_cls = TASKS[check_task(task)]
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"demo file {path} does not exist")
    demos = load_hand_dapg_demos(path)
    obs_dim, act_dim = demos[0]["observations"].shape[1], demos[0]["actions"].shape[1]
    if (obs_dim, act_dim) != (task_cls.obs_dim, task_cls.act_dim):
        raise ValueError(
            f"demo file {path} has observations of size {obs_dim} and actions of size {act_dim}; "
            f"task {task} expects {task_cls.obs_dim} and {task_cls.act_dim}"
        )
    return demos


__all__ = ["load_demos", "load_hand_dapg_demos"]
