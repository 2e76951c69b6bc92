"""Configs composed from conf/ as `dexrl` composes them from its command line, for tests that build runs."""

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from dexrl.cli._hydra import CONF_DIR, register_configs
from dexrl.experiment import ExperimentConfig


def hydra_config(*overrides, hydra: bool = False):
    """The DictConfig of `dexrl <overrides>` (with Hydra's own node if hydra)."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=hydra)


def composed(*overrides) -> ExperimentConfig:
    """The typed ExperimentConfig of `dexrl <overrides>`."""
    return OmegaConf.to_object(hydra_config(*overrides))
