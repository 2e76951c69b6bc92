"""Files that survive a crash: written to a temporary file, then renamed into place."""

import os
from pathlib import Path
from typing import IO, Callable

__all__ = ["write_atomically", "write_text_atomically"]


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
