"""The training run: typed config, experiment loop, checkpoints, metrics."""

from ..config import (DemosConfig, EvalSettings, ExperimentConfig, PolicyGradientConfig, RewardConfig,
                     TaskConfig)
from .experiment import Experiment

__all__ = ["Experiment", "ExperimentConfig", "TaskConfig", "RewardConfig", "DemosConfig", "EvalSettings",
           "PolicyGradientConfig"]
