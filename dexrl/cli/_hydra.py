"""What every entry point shares: where conf/ is, and clear errors instead of tracebacks."""

import functools
import os
import sys
from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf.errors import OmegaConfBaseException

from ..config import EvalConfig, ExperimentConfig, GenerateConfig, PolicyGradientConfig, ReplayConfig

CONF_DIR = Path(os.environ.get("DEXRL_CONF", Path(__file__).resolve().parents[2] / "conf"))

# errors a user can fix: bad input files, sizes, values
USER_ERRORS = (ValueError, FileNotFoundError, TypeError, KeyError, OmegaConfBaseException)


def friendly_errors(prog: str):
    """Print 'prog: error: message' and exit 2 for a user error, before any work is lost."""

    def wrap(fn):
        @functools.wraps(fn)
        def run(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except USER_ERRORS as e:
                message = e.args[0] if isinstance(e, KeyError) and e.args else str(e).splitlines()[0]
                print(f"{prog}: error: {message}", file=sys.stderr)
                sys.exit(2)

        return run

    return wrap


def register_configs() -> None:
    """The dataclass schemas that conf/'s YAML files name in their defaults lists."""
    cs = ConfigStore.instance()
    cs.store(name="experiment_schema", node=ExperimentConfig)
    cs.store(group="algo", name="policy_gradient_schema", node=PolicyGradientConfig)
    cs.store(name="eval_schema", node=EvalConfig)
    cs.store(name="replay_schema", node=ReplayConfig)
    cs.store(name="generate_schema", node=GenerateConfig)
