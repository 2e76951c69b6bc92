"""What every entry point shares: where conf/ is, and clear errors instead of tracebacks."""

import functools
import os
import sys
from pathlib import Path

from omegaconf.errors import OmegaConfBaseException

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
