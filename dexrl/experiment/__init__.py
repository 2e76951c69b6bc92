"""The training run: typed config, experiment loop, checkpoints, metrics."""

from ..config import (DemosConfig, EvalSettings, ExperimentConfig, PolicyGradientConfig, RewardConfig,
                     TaskConfig)
from .experiment import Experiment, RunRefused
from .stop import RunStopped

__all__ = ["Experiment", "RunRefused", "RunStopped", "ExperimentConfig", "TaskConfig", "RewardConfig", "DemosConfig",
           "EvalSettings", "PolicyGradientConfig"]
