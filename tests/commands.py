"""The dexrl commands run as a user runs them: a fresh Python process, its output captured."""

import subprocess
import sys
from functools import partial
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def dexrl_command(name: str, *args: str, cwd=REPO, timeout: float = 600, **kw) -> subprocess.CompletedProcess:
    """`python -m dexrl.cli.<name> args` in cwd (the repo by default: the default data paths are relative to it)."""
    return subprocess.run([sys.executable, "-m", f"dexrl.cli.{name}", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, **kw)


train_cli = partial(dexrl_command, "train")
eval_cli = partial(dexrl_command, "eval")
demos_cli = partial(dexrl_command, "demos")
report_cli = partial(dexrl_command, "report")
