"""dexrl [group=option ...] [key=value ...]: one training run, or a sweep with -m.

    dexrl                                     DAPG on door with the human demos
    dexrl algo=dapg task=pen reward=sparse demos=expert   (expert-made demos: README)
    dexrl -m seed=0,1,2 algo=npg

The run folder is outputs/runs/<task>-<algo>-<reward>[-<demos>demos]/seed<k>
(hydra.run.dir to change it); resume=true continues the run in it from its latest checkpoint
(the default for the jobs of a sweep, so that a sweep run again skips its finished runs).
Ctrl-C stops a run at once; SIGTERM (SIGUSR1/2) at the end of its iteration, checkpointed.
"""

import logging
import os
import re
import shlex
import sys
import warnings
from pathlib import Path

from . import refuse_unknown_renderer

refuse_unknown_renderer("dexrl")  # before the imports below load MuJoCo

import hydra
from hydra.core.hydra_config import HydraConfig

from ..experiment import Experiment, ExperimentConfig, RunStopped
from ..run_folder import CHECKPOINT_DIR, checkpoint_iteration, latest_checkpoint
from ..skipped_update import SkippedUpdate
from ._hydra import CONF_DIR, friendly_errors, register_configs, typed_config


def log_warnings() -> None:
    """Warnings into the run folder's train.log, not only stderr; skipped updates each time (Python shows a
    warning from one line once per process, and a value fit skipped at two iterations warns alike)."""
    logging.captureWarnings(True)
    warnings.filterwarnings("always", category=SkippedUpdate)


@friendly_errors("dexrl")
def _main(cfg) -> dict:
    log_warnings()
    config: ExperimentConfig = typed_config(cfg)
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    try:
        summary = Experiment(config, run_dir).run()
    except (KeyboardInterrupt, RunStopped) as stopped:  # Ctrl-C, SIGTERM: what is kept and how to go on
        if os.environ.get("DEXRL_DEBUG"):
            raise
        if isinstance(stopped, KeyboardInterrupt):
            sys.exit(_stopped(run_dir, "interrupted", 130))  # the shell's code for a process ended by SIGINT
        again = " (a second one: at once)" if stopped.at_once else ""
        sys.exit(_stopped(run_dir, f"stopped by {stopped}{again}", stopped.exit_code))
    print(" ".join(f"{k}={_flat(v)}" for k, v in summary.items()))
    return summary


def _stopped(run_dir: Path, what: str, code: int) -> int:
    latest = latest_checkpoint(run_dir / CHECKPOINT_DIR)
    if latest is None:
        kept = "it had no checkpoint yet: the same command starts it afresh"
    else:
        kept = (f"its latest checkpoint, of iteration {checkpoint_iteration(latest)}, is {latest}: "
                f"`{resume_command(run_dir)}` continues from there")
    print(f"dexrl: {what}; {kept}", file=sys.stderr)
    return code


def resume_command(run_dir: Path) -> str:
    """This run's command line with resume=true: the same overrides (a resumed run must be the same run),
    and its folder."""
    given = [o for o in HydraConfig.get().overrides.task if o.split("=", 1)[0].lstrip("+~") != "resume"]
    return shlex.join(["dexrl", *given, "resume=true", f"hydra.run.dir={_hydra_string(str(run_dir))}"])


def _hydra_string(value: str) -> str:
    """value as a Hydra override reads it back: quoted unless plain (a ',' would make a sweep, '(' an error)."""
    if re.fullmatch(r"[\w./-]+", value):
        return value
    return "'" + value.replace("'", "\\'") + "'"


def _flat(value) -> str:
    """One word per key on the summary line: {"mujoco": "4.0.1", ...} as mujoco==4.0.1,..."""
    return ",".join(f"{k}=={v}" for k, v in value.items()) if isinstance(value, dict) else str(value)


def main() -> None:
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")(_main)()


if __name__ == "__main__":
    main()
