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
    torch.save(state, tmp)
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
    return torch.load(path, map_location="cpu", weights_only=True)
