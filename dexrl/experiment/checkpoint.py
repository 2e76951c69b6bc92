"""Checkpoints that survive a crash: written to a temporary file, then renamed into place."""

import os
from pathlib import Path
from typing import Optional

import torch

KEEP = 2  # the newest checkpoints kept; older ones are removed


def save_checkpoint(directory: Path, iteration: int, state: dict) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"iter_{iteration:06d}.pt"
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())  # on disk before the rename makes it the latest: a power cut leaves the older one
    os.replace(tmp, path)
    for old in sorted(directory.glob("iter_*.pt"))[:-KEEP]:
        old.unlink()
    return path


def latest_checkpoint(directory: Path) -> Optional[Path]:
    found = sorted(Path(directory).glob("iter_*.pt"))
    return found[-1] if found else None


def checkpoint_iteration(path: Path) -> int:
    """The iteration a checkpoint was written at, from its name."""
    return int(Path(path).stem.removeprefix("iter_"))


def load_checkpoint(path: Path) -> dict:
    """The checkpoint's state; a ValueError naming the file (and the one before it) if it cannot be read."""
    path = Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated, overwritten or not a checkpoint: torch's errors vary
        older = [p for p in sorted(path.parent.glob("iter_*.pt")) if p.name < path.name]
        fix = (f"remove it to resume from the one before, {older[-1]}" if older else
               "remove it (and resume=true starts the run afresh), or choose another run folder")
        reason = (str(e).splitlines() or [type(e).__name__])[0]
        raise ValueError(f"checkpoint {path} cannot be read ({reason}): {fix}") from None
