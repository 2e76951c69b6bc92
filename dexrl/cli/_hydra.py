"""What every entry point shares: where conf/ is, and clear errors instead of tracebacks."""

import dataclasses
import difflib
import functools
import os
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import MISSING, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .._errors import first_line
from ..config import (DDPGConfig, EvalConfig, ExperimentConfig, GenerateConfig, PolicyGradientConfig, ReplayConfig,
                      demos_read, run_name)
from ..experiment import RunRefused
from ..run_folder import FAILURE_FILE


def _conf_dir() -> Path:
    """DEXRL_CONF if set; else dexrl/conf in an installed wheel, or conf/ at the root of a checkout."""
    if "DEXRL_CONF" in os.environ:
        return Path(os.environ["DEXRL_CONF"])
    package = Path(__file__).resolve().parents[1]
    installed = package / "conf"
    return installed if installed.is_dir() else package.parent / "conf"


CONF_DIR = _conf_dir()

# errors a user can fix: bad input files, sizes, values (anything else is a bug: its traceback is shown)
USER_ERRORS = (ValueError, FileNotFoundError, OmegaConfBaseException)


def threads_per_job(n_jobs: int) -> int:
    """MuJoCo threads for each of n_jobs runs side by side (joblib's n_jobs: -1 one per core)."""
    cores = len(os.sched_getaffinity(0))
    jobs = n_jobs if n_jobs > 0 else max(1, cores + 1 + n_jobs)
    return max(1, cores // jobs)


# at import, so that a sweep's worker processes, which import the entry point, know it too
OmegaConf.register_new_resolver("dexrl.threads_per_job", threads_per_job, replace=True)
OmegaConf.register_new_resolver("dexrl.run_name", run_name, replace=True)
OmegaConf.register_new_resolver("dexrl.demos_read", demos_read, replace=True)


def sweeping() -> bool:
    """Whether this is one job of a sweep (-m): `resume`'s default, so that a sweep run again skips its finished runs."""
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


OmegaConf.register_new_resolver("dexrl.sweeping", sweeping, replace=True)


def _sweep_failure_file() -> Optional[Path]:
    """Where this job records its error if it is one job of a sweep (-m), else None."""
    if not sweeping():
        return None
    return Path(HydraConfig.get().runtime.output_dir) / FAILURE_FILE


def friendly_errors(prog: str):
    """Print 'prog: error: message' and exit 2 for a user error, before any work is lost.

    Ctrl-C prints 'prog: interrupted' and exits 130 (the shell's code for SIGINT), without a traceback.

    In a sweep, a job's error is written to error.txt in its run folder and
    raised instead, so that Hydra marks that job failed and runs the others;
    a RunRefused leaves the folder's error.txt as it was (none, or the earlier
    failure of the run in it), since that run is another's.
    """

    def wrap(fn):
        @functools.wraps(fn)
        def run(*args, **kwargs):
            failure = _sweep_failure_file()
            earlier = None  # an earlier attempt's error: gone once this one runs
            if failure is not None and failure.is_file():
                earlier = failure.read_text(errors="replace")
                failure.unlink()
            try:
                return fn(*args, **kwargs)
            except KeyboardInterrupt:
                if os.environ.get("DEXRL_DEBUG"):
                    raise
                print(f"{prog}: interrupted", file=sys.stderr)
                sys.exit(130)
            except Exception as e:
                message = str(e.args[0]) if isinstance(e, KeyError) and e.args else first_line(e)
                message = message or type(e).__name__
                if failure is not None:
                    if not isinstance(e, RunRefused):
                        failure.parent.mkdir(parents=True, exist_ok=True)
                        failure.write_text(f"{message}\n\n{traceback.format_exc()}")
                    elif earlier is not None:  # the folder's own run failed before: it still has
                        failure.write_text(earlier)
                    print(f"{prog}: error in {failure.parent}: {message}", file=sys.stderr)
                    raise
                if not isinstance(e, USER_ERRORS) or os.environ.get("DEXRL_DEBUG"):
                    raise
                print(f"{prog}: error: {message} (DEXRL_DEBUG=1 shows the traceback)", file=sys.stderr)
                sys.exit(2)

        return run

    return wrap


def typed_config(cfg):
    """The composed config as its dataclasses. A key they do not have (added with +key=value, which Hydra
    suggests for a key it does not know) would be dropped without a word: it is refused, naming it."""
    typed = OmegaConf.to_object(cfg)
    known = dataclasses.asdict(typed)
    unknown = _unknown_keys(OmegaConf.to_container(cfg, resolve=False), known)
    if unknown:
        hints = [_with_closest(key, _keys(known)) for key in unknown]
        raise ValueError(f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(hints)}: not a setting of this "
                         "command (+key=value adds a key to the config, but nothing reads it)")
    return typed


def _unknown_keys(given: dict, known: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in given.items():
        if key not in known:
            out.append(f"{prefix}{key}")
        elif isinstance(value, dict) and isinstance(known[key], dict):
            out += _unknown_keys(value, known[key], f"{prefix}{key}.")
    return out


def _with_closest(key: str, keys: list[str]) -> str:
    closest = difflib.get_close_matches(key, keys, 1)
    return f"{key} (did you mean {closest[0]}?)" if closest else key


def _keys(tree: dict, prefix: str = "") -> list[str]:
    return [k for key, value in tree.items()
            for k in ([f"{prefix}{key}"] + (_keys(value, f"{prefix}{key}.") if isinstance(value, dict) else []))]


@dataclass
class RunSchema(ExperimentConfig):
    """ExperimentConfig as Hydra's schema: algo takes the type of the algo group's own schema, any family."""

    algo: Any = MISSING


def register_configs() -> None:
    """The dataclass schemas that conf/'s YAML files name in their defaults lists."""
    cs = ConfigStore.instance()
    cs.store(name="experiment_schema", node=RunSchema)
    cs.store(group="algo", name="policy_gradient_schema", node=PolicyGradientConfig)
    cs.store(group="algo", name="ddpg_schema", node=DDPGConfig)
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="replay_schema", node=ReplayConfig)
    cs.store(name="generate_schema", node=GenerateConfig)
