"""The four ADROIT tasks of the DAPG paper as one batched TorchRL environment."""

from typing import Optional

from .adroit_env import FRAME_SKIP, REWARDS, AdroitEnv, check_scales, check_task
from .tasks import TASKS


def make_env(task: str, num_envs: int = 1, reward: str = "shaped", seed: Optional[int] = None,
             **options) -> AdroitEnv:
    """A TorchRL env with batch_size [num_envs] for task in relocate, pen, door, hammer.

    options: mass_scale, size_scale (a number, or [low, high] drawn at every
    reset), threads (MuJoCo threads; 0 uses all cores).
    """
    check_task(task)
    allowed = {"mass_scale", "size_scale", "threads"}
    unknown = set(options) - allowed
    if unknown:
        raise TypeError(f"make_env got unknown option(s) {sorted(unknown)}; valid options: {sorted(allowed)}")
    return AdroitEnv(task, num_envs=num_envs, reward=reward, seed=seed, **options)


__all__ = ["make_env", "check_task", "check_scales", "AdroitEnv", "TASKS", "REWARDS", "FRAME_SKIP"]
