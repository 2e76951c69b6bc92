"""Typed configs: one dataclass per Hydra group, registered as schemas.

Hydra checks every key and type against these at start, so a misspelt key or a
wrong type fails before any work. The experiment and tools take these plain
dataclasses, so they run from Python without Hydra.
"""

from dataclasses import dataclass
from typing import Any

from hydra.core.config_store import ConfigStore


@dataclass
class EvalConfig:
    """dexrl-eval: roll out a policy with its mean action."""

    task: str = "door"
    policy: str = "???"  # a dexrl policy/checkpoint or an mjrl pickle
    episodes: int = 100
    seed: int = 0
    reward: str = "shaped"
    num_envs: int = 0  # 0: min(episodes, 100)
    threads: int = 0  # MuJoCo threads, 0: all cores
    mass_scale: Any = 1.0  # a number, or [low, high]
    size_scale: Any = 1.0
    stochastic: bool = False  # sample actions instead of the mean
    torch_threads: int = 1


@dataclass
class ReplayConfig:
    """dexrl-demos replay: re-run recorded demonstrations' actions in the env."""

    task: str = "door"
    path: str = "???"
    skip: int = 0  # leading steps left out of both returns (recordings start before init_state_dict)


def register_configs() -> None:
    cs = ConfigStore.instance()
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="replay_schema", node=ReplayConfig)
