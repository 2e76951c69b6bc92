"""What a dexrl run folder holds, by name, how its metric files' lines read, and the refusal to train in another's.

Written by dexrl.experiment (and, for a failed sweep job, dexrl.cli), read by
dexrl-report, dexrl-eval and resume=true. No torch: the report
imports them without the trainer.
"""

import math
from pathlib import Path
from typing import Optional

CONFIG_FILE = "config.json"  # the run's typed config, written when the run claims the folder
SUMMARY_FILE = "summary.json"  # written when the run has ended
LOCK_FILE = "run.lock"  # locked (flock) by the process that trains the run
FAILURE_FILE = "error.txt"  # a failed sweep job's error
POLICY_FILE = "policy.pt"  # the policy at the end of the run
CHECKPOINT_DIR = "checkpoints"  # iter_<iteration>.pt, the newest few
METRICS_DIR = "metrics"  # scalars/<name>.csv, torchrl's CSVLogger's
WANDB_DIR = "wandb"  # offline-run-* folders, one per attempt


class RunRefused(ValueError):
    """The run folder holds another run (or one in use): none of its files was touched by dexrl.

    In a sweep no error.txt is written for it, which would mark that other run failed
    (Hydra itself rewrites the folder's .hydra/ and adds to its train.log before dexrl starts);
    nor for any error before the job's run claims a folder that holds a run.
    """


_claimed: set[Path] = set()  # the run folders this process has claimed to train in, since forget_claims()


def note_claimed(run_dir: Path) -> None:
    """A run of this process holds run_dir from now on: its errors are that run's (see claimed_here)."""
    _claimed.add(Path(run_dir).resolve())


def claimed_here(run_dir: Path) -> bool:
    """Whether a run of this process has claimed run_dir since forget_claims() (its errors since are that run's)."""
    return Path(run_dir).resolve() in _claimed


def forget_claims() -> None:
    """At a job's start: the jobs of a sweep that one process runs in turn may share a folder, and a claim
    by an earlier one does not make this one's errors the run's."""
    _claimed.clear()


def checkpoint_name(iteration: int) -> str:
    return f"iter_{iteration:06d}.pt"


def checkpoints(directory: Path) -> list[Path]:
    """A checkpoint folder's checkpoints (iter_<digits>.pt: not a copy a user named iter_backup.pt), oldest first."""
    found = [p for p in Path(directory).glob("iter_*.pt") if p.stem.removeprefix("iter_").isdigit()]
    return sorted(found, key=checkpoint_iteration)


def latest_checkpoint(directory: Path) -> Optional[Path]:
    found = checkpoints(directory)
    return found[-1] if found else None


def checkpoint_iteration(path: Path) -> int:
    """The iteration a checkpoint was written at, from its name."""
    return int(Path(path).stem.removeprefix("iter_"))


def scalar_lines(text: str) -> list[tuple[str, Optional[tuple[int, float]]]]:
    """Each non-blank line of a metric file as torchrl's CSVLogger writes it ("step,value\\n") with its
    (step, value), or None where it is malformed, damaged by a crash or cut off: a last line without its
    newline is cut off however it reads ("37,0.9" may have been "37,0.95")."""
    lines = text.splitlines()
    ends = text.endswith(("\n", "\r"))
    return [(line, None if k == len(lines) - 1 and not ends else _scalar_line(line))
            for k, line in enumerate(lines) if line.strip()]


def _scalar_line(line: str) -> Optional[tuple[int, float]]:
    try:
        step, value = line.split(",")
        step_f, value_f = float(step), float(value)
    except ValueError:
        return None
    return (int(step_f), value_f) if math.isfinite(step_f) else None
