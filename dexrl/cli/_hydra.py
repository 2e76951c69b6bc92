"""What every Hydra entry point shares: where conf/ is, the schemas, the resolvers, the typed config."""

import copy
import dataclasses
import difflib
import importlib
import os
import sys
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from omegaconf import MISSING, OmegaConf
from omegaconf.errors import InterpolationResolutionError

from ..config import (DDPGConfig, EvalConfig, ExperimentConfig, GenerateConfig, PolicyGradientConfig, ReplayConfig,
                      RUN_NAME_KEYS, RunNameRefused, check_plain_name, demos_read, run_name)
from .._atomic import check_writable_folder
from .._errors import first_line
from ._errors import friendly_errors, sweeping

__all__ = ["CONF_DIR", "friendly_errors", "register_configs", "typed_config"]


def _conf_dir() -> Path:
    """DEXRL_CONF if set; else dexrl/conf in an installed wheel, or conf/ at the root of a checkout."""
    if "DEXRL_CONF" in os.environ:
        return Path(os.environ["DEXRL_CONF"])
    package = Path(__file__).resolve().parents[1]
    installed = package / "conf"
    return installed if installed.is_dir() else package.parent / "conf"


CONF_DIR = _conf_dir()


def threads_per_job(n_jobs: int) -> int:
    """MuJoCo threads for each of n_jobs runs side by side (joblib's n_jobs: -1 one per core)."""
    cores = len(os.sched_getaffinity(0))
    jobs = n_jobs if n_jobs > 0 else max(1, cores + 1 + n_jobs)
    return max(1, cores // jobs)


def command_help(module: str, *groups: str) -> str:
    """--help's header (conf/hydra/help/dexrl.yaml): the entry point's docstring, then the groups the command
    reads with their options (conf/'s files), not every group in conf/ nor the schemas behind them. Its $ are
    doubled: Hydra fills the template in with string.Template."""
    usage = importlib.import_module(module).__doc__.replace("$", "$$")
    options = "\n".join(f"{g}: {', '.join(sorted(p.stem for p in (CONF_DIR / g).glob('*.yaml')))}" for g in groups)
    return (f"{usage}\n== Configuration groups ==\nCompose your configuration from those groups (group=option)\n\n"
            f"{options}\n")


# at import, so that a sweep's worker processes, which import the entry point, know it too
OmegaConf.register_new_resolver("dexrl.threads_per_job", threads_per_job, replace=True)
OmegaConf.register_new_resolver("dexrl.run_name", run_name, replace=True)
OmegaConf.register_new_resolver("dexrl.demos_read", demos_read, replace=True)
OmegaConf.register_new_resolver("dexrl.sweeping", sweeping, replace=True)
OmegaConf.register_new_resolver("dexrl.help", command_help, replace=True)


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
    for key, value in _lists_of_numbers(typed):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ValueError(f"{key} must be a list of numbers, got {value!r}")
    return typed


def _lists_of_numbers(section, prefix: str = "") -> list[tuple[str, list]]:
    """(key, value) of each list[int] or list[float] setting: OmegaConf checks their elements' types but lets a
    list in as an element (grid.mass=[[1,2]]), so they are checked here."""
    found, hints = [], typing.get_type_hints(type(section))
    for f in dataclasses.fields(section):
        value = getattr(section, f.name)
        if dataclasses.is_dataclass(value):
            found += _lists_of_numbers(value, f"{prefix}{f.name}.")
        elif typing.get_origin(hints[f.name]) is list and typing.get_args(hints[f.name]) in ((int,), (float,)):
            found.append((f"{prefix}{f.name}", value))
    return found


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
    """The dotted names of tree's values, not of its sections: a key given where none is known is one of them."""
    return [k for key, value in tree.items()
            for k in (_keys(value, f"{prefix}{key}.") if isinstance(value, dict) and value else [f"{prefix}{key}"])]


# OmegaConf's words before the message of an exception a resolver raised: run_name's refusal
REFUSED_NAME = f"{RunNameRefused.__name__} raised while resolving interpolation: "


class RunFolderCheck(Callback):
    """Refuses a run (or sweep) folder that cannot be made or written, or whose name run_name refuses, before
    Hydra makes it and opens its log there, which would fail with a traceback (a file in its place, a
    read-only disk). conf/'s commands name it in hydra.callbacks, with the command's name for the message."""

    def __init__(self, prog: str) -> None:
        self.prog = prog

    def on_run_start(self, config, **kwargs) -> None:
        self._check(config, "run.dir")

    def on_multirun_start(self, config, **kwargs) -> None:
        self._check(config, "sweep.dir")
        self._check(config, "sweep.subdir", writable=False)  # the jobs', with the values given once
        self._check_swept_names(config)

    def _check_swept_names(self, config) -> None:
        """Each value of a swept name (algo.name=a,b/c): Hydra resolves a job's folder outside its handling of
        the job's errors, so a refused name there would end the whole sweep with a traceback."""
        if "dexrl.run_name" not in str(OmegaConf.to_container(config.hydra.sweep, resolve=False)["subdir"]):
            return
        for override in OverridesParser.create().parse_overrides(list(config.hydra.overrides.task)):
            if override.key_or_group not in RUN_NAME_KEYS or not override.is_sweep_override():
                continue
            try:
                values = list(override.sweep_iterator())
            except HydraException:  # no list of values (interval(...)): Hydra's basic sweeper refuses it
                continue
            for value in values:
                try:
                    check_plain_name(override.key_or_group, getattr(value, "text", value))  # quoted: its text
                except RunNameRefused as e:
                    self._refuse(str(e))

    def _check(self, config, key: str, writable: bool = True) -> None:
        config = copy.deepcopy(config)  # resolving caches ${now:...}, which every job's config would then share
        HydraConfig.instance().set_config(config)  # for ${hydra:...}: Hydra sets it again before it runs a job
        try:
            folder = OmegaConf.select(config.hydra, key, throw_on_resolution_failure=True)
        except InterpolationResolutionError as e:
            if str(e).startswith(REFUSED_NAME):
                self._refuse(first_line(e).removeprefix(REFUSED_NAME))
            return  # what else fails to resolve here (hydra.job.num in a sweep) Hydra resolves, or reports, itself
        if writable and not str(folder or "").strip():  # Hydra would write the run into the current folder
            self._refuse(f"hydra.{key} must name a folder, got {folder!r}")
        if writable:
            try:
                check_writable_folder(Path(folder), f"hydra.{key}={folder}")
            except ValueError as e:
                self._refuse(first_line(e))

    def _refuse(self, message: str) -> None:
        """Exit as friendly_errors does: Hydra would print a traceback for an exception raised here."""
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(2)


@dataclass
class RunSchema(ExperimentConfig):
    """ExperimentConfig as Hydra's schema: algo takes the type of the algo group's own schema, any family."""

    algo: Any = MISSING


def register_configs() -> None:
    """The dataclass schemas that conf/'s YAML files name in their defaults lists."""
    cs = ConfigStore.instance()
    cs.store(name="experiment_schema", node=RunSchema)
    cs.store(group="schema/algo", name="policy_gradient", node=PolicyGradientConfig)
    cs.store(group="schema/algo", name="ddpg", node=DDPGConfig)
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="replay_schema", node=ReplayConfig)
    cs.store(name="generate_schema", node=GenerateConfig)
