"""Test processes keep their caches and logs out of the user's home: W&B's service and system monitor would
add log files under ~/.cache/wandb for every run a test makes (the subprocesses the tests start inherit this)."""

import atexit
import os
import shutil
import tempfile

_CACHE = tempfile.mkdtemp(prefix="dexrl-tests-cache-")
os.environ["XDG_CACHE_HOME"] = _CACHE
os.environ["WANDB_X_DISABLE_STATS"] = "true"  # the system monitor logs to the home folder whatever the cache
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
