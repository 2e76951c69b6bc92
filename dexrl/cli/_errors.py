"""Clear errors instead of tracebacks, for every entry point; no Hydra, torch or MuJoCo at import
(dexrl-report uses it without them)."""

import functools
import os
import sys
import traceback
from pathlib import Path
from typing import Optional

from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

from .._errors import first_line
from ..run_folder import CONFIG_FILE, FAILURE_FILE, RunRefused, claimed_here, forget_claims

# errors a user can fix: bad input files, sizes, values, folders that cannot be written (OSError: missing,
# not permitted, a name too long, a full disk); anything else is a bug, and its traceback is shown
USER_ERRORS = (ValueError, OSError, OmegaConfBaseException)


def sweeping() -> bool:
    """Whether this is one job of a sweep (-m): `resume`'s default, so that a sweep run again skips its finished runs.

    A process that never imported Hydra (dexrl-report) is no Hydra job.
    """
    if "hydra" not in sys.modules:
        return False
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def _sweep_failure_file() -> Optional[Path]:
    """Where this job records its error if it is one job of a sweep (-m), else None."""
    if not sweeping():
        return None
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir) / FAILURE_FILE


def friendly_errors(prog: str):
    """Print 'prog: error: message' and exit 2 for a user error, before any work is lost.

    Ctrl-C prints 'prog: interrupted' and exits 130 (the shell's code for SIGINT), without a traceback.

    In a sweep, a job's error is written to error.txt in its run folder and
    raised instead, so that Hydra marks that job failed and runs the others;
    a RunRefused, or any error before the job's run claims a folder that holds
    a run, leaves the folder as it was (no error.txt, or the earlier failure
    of the run in it), since that run is not this error's. (A run that sets up
    in a folder, in a sweep or not, clears its error.txt: Experiment._take_over.)
    """

    def wrap(fn):
        @functools.wraps(fn)
        def run(*args, **kwargs):
            failure = _sweep_failure_file()
            held = failure is not None and (failure.parent / CONFIG_FILE).is_file()  # a run there before this job
            forget_claims()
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
                if isinstance(e, MissingMandatoryValue) and e.full_key:  # a key the config leaves to the user
                    message = f"{e.full_key} is required: give it on the command line ({e.full_key}=...)"
                if failure is not None:
                    if not isinstance(e, RunRefused) and (not held or claimed_here(failure.parent)):
                        failure.parent.mkdir(parents=True, exist_ok=True)
                        failure.write_text(f"{message}\n\n{traceback.format_exc()}")
                    print(f"{prog}: error in {failure.parent}: {message}", file=sys.stderr)
                    raise
                if not isinstance(e, USER_ERRORS) or os.environ.get("DEXRL_DEBUG"):
                    raise
                print(f"{prog}: error: {message} (DEXRL_DEBUG=1 shows the traceback)", file=sys.stderr)
                sys.exit(2)

        return run

    return wrap
