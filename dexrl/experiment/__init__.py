"""The training run: typed config, experiment loop, checkpoints, metrics."""

from ..config import (DemosConfig, EvalSettings, ExperimentConfig, PolicyGradientConfig, RewardConfig,
                     TaskConfig)
from .experiment import Experiment, RunRefused

__all__ = ["Experiment", "RunRefused", "ExperimentConfig", "TaskConfig", "RewardConfig", "DemosConfig", "EvalSettings",
           "PolicyGradientConfig"]
