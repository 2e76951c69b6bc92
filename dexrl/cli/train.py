"""dexrl [group=option ...] [key=value ...]: one training run, or a sweep with -m.

    dexrl                                     DAPG on door with the human demos
    dexrl algo=dapg task=pen reward=sparse demos=expert   (expert-made demos: README)
    dexrl -m seed=0,1,2 algo=npg

The run folder is outputs/runs/<task>-<algo>-<reward>[-<demos>demos]/seed<k>
(hydra.run.dir to change it); resume=true continues the run in it from its latest checkpoint
(the default for the jobs of a sweep, so that a sweep run again skips its finished runs).
"""

import logging
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from ..experiment import Experiment, ExperimentConfig
from ._hydra import CONF_DIR, friendly_errors, register_configs


@friendly_errors("dexrl")
def _main(cfg) -> dict:
    logging.captureWarnings(True)  # skipped updates warn: into the run folder's train.log, not only stderr
    algo = HydraConfig.get().runtime.choices.get("algo", "")
    if algo.endswith("_schema"):  # registered in the algo group for the YAML files' defaults lists
        options = sorted(p.stem for p in (Path(CONF_DIR) / "algo").glob("*.yaml"))
        raise ValueError(f"algo={algo} is the schema the algo configs build on, not an algorithm; "
                         f"valid algos: {', '.join(options)}")
    config: ExperimentConfig = OmegaConf.to_object(cfg)
    experiment = Experiment(config, Path(HydraConfig.get().runtime.output_dir))
    summary = experiment.run()
    print(" ".join(f"{k}={_flat(v)}" for k, v in summary.items()))
    return summary


def _flat(value) -> str:
    """One word per key on the summary line: {"mujoco": "4.0.1", ...} as mujoco==4.0.1,..."""
    return ",".join(f"{k}=={v}" for k, v in value.items()) if isinstance(value, dict) else str(value)


def main() -> None:
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")(_main)()


if __name__ == "__main__":
    main()
