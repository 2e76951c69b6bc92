"""Files that survive a crash: written to a temporary file, then renamed into place."""

import os
from pathlib import Path
from typing import IO, Callable

import torch

from .._errors import first_line
from ..run_folder import checkpoint_name, checkpoints

KEEP = 2  # the newest checkpoints kept; older ones are removed


def write_atomically(path: Path, write: Callable[[IO], None], mode: str = "wb") -> Path:
    """write(file) into a temporary file beside path, on disk, then renamed to path: a crash at any
    point leaves either the old file or the new one whole, never a part of either."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, mode, **({} if "b" in mode else {"newline": ""})) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())  # on disk before the rename makes it the file: a power cut leaves the older one
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_text_atomically(path: Path, text: str) -> Path:
    return write_atomically(path, lambda f: f.write(text), mode="w")


def save_checkpoint(directory: Path, iteration: int, state: dict) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = write_atomically(directory / checkpoint_name(iteration), lambda f: torch.save(state, f))
    for old in checkpoints(directory)[:-KEEP]:
        old.unlink()
    return path


def load_checkpoint(path: Path) -> dict:
    """The checkpoint's state; a ValueError naming the file (and the one before it) if it cannot be read."""
    path = Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated, overwritten or not a checkpoint: torch's errors vary
        older = [p for p in checkpoints(path.parent) if p.name < path.name]
        fix = (f"remove it to resume from the one before, {older[-1]}" if older else
               "remove it (and resume=true starts the run afresh), or choose another run folder")
        raise ValueError(f"checkpoint {path} cannot be read ({first_line(e)}): {fix}") from None
