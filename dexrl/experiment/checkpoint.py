"""Checkpoints: written whole or not at all, the newest few kept."""

from collections.abc import Sequence
from pathlib import Path

import torch

from .._atomic import write_atomically
from .._errors import first_line
from ..run_folder import checkpoint_name, checkpoints

KEEP = 2  # the newest checkpoints kept; older ones are removed


def save_checkpoint(directory: Path, iteration: int, state: dict) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = write_atomically(directory / checkpoint_name(iteration), lambda f: torch.save(state, f))
    for old in checkpoints(directory)[:-KEEP]:
        old.unlink()
    return path


def load_checkpoint(path: Path, required: Sequence[str] = ()) -> dict:
    """The checkpoint's state; a ValueError naming the file (and the one before it) if it cannot be read or
    lacks one of the required keys."""
    path = Path(path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated, overwritten or not a checkpoint: torch's errors vary
        fix = unusable_checkpoint_fix(path)
        raise ValueError(f"checkpoint {path} cannot be read ({first_line(e)}): {fix}") from None
    missing = [key for key in required if not isinstance(state, dict) or key not in state]
    if missing:
        raise ValueError(f"checkpoint {path} is not a dexrl run's checkpoint (it has no {', '.join(missing)}): "
                         f"{unusable_checkpoint_fix(path)}")
    return state


def unusable_checkpoint_fix(path: Path) -> str:
    """What to do about a checkpoint that cannot be resumed from: fall back to the one before it, if any."""
    found = checkpoints(path.parent)
    older = found[:found.index(path)] if path in found else []
    return (f"remove it to resume from the one before, {older[-1]}" if older else
            "remove it (and resume=true starts the run afresh), or choose another run folder")
