"""Files that survive a crash: written to a temporary file, then renamed into place; and folders checked
for writing before the work that fills them."""

import os
import re
import tempfile
from pathlib import Path
from typing import IO, Callable

from ._errors import first_line

__all__ = ["check_writable_folder", "remove_cut_off_writes", "write_atomically", "write_text_atomically"]

TEMPORARY = re.compile(r".+\.[a-z0-9_]{8}\.tmp")  # write_atomically's temporary files: <name>.<mkstemp's 8>.tmp


def write_atomically(path: Path, write: Callable[[IO], None], mode: str = "wb") -> Path:
    """write(file) into a temporary file beside path, on disk, then renamed to path: a crash at any
    point leaves either the old file or the new one whole, never a part of either. The temporary
    file's name is its own, so that with two writers of path (two dexrl-eval runs started in the same
    second share a folder) it is one's whole file, the later rename's."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.", suffix=".tmp")
    tmp = Path(name)
    try:
        try:
            with open(fd, mode, **({} if "b" in mode else {"newline": ""})) as f:
                os.chmod(f.fileno(), 0o666 & ~_umask())  # as open() would make it (mkstemp's is 0600)
                write(f)
                f.flush()
                os.fsync(f.fileno())  # on disk before the rename makes it the file: a power cut leaves the older one
        except (OSError, RuntimeError) as e:  # the write, or a flush of what it buffered (also on close)
            raise _named_failure(path, e) from e
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def remove_cut_off_writes(folders) -> None:
    """Remove the temporary files that writes cut off by SIGKILL left in folders: whole checkpoints' worth,
    for DDPG's replay memory. Only for folders nothing else writes into now (a claimed run's)."""
    for folder in folders:
        for path in Path(folder).glob("*.tmp"):
            if TEMPORARY.fullmatch(path.name) and path.is_file():
                path.unlink(missing_ok=True)


def _named_failure(path: Path, error: Exception) -> Exception:
    """A failed write (a full disk) as an OSError that names path; another error as it is. torch.save's zip
    writer turns the OSError into a RuntimeError ("unexpected pos ..."), which would read as dexrl's bug."""
    failure = error.__context__ if isinstance(error, RuntimeError) else error
    if not isinstance(failure, OSError):
        return error
    message = f"cannot write {path}: {failure.strerror or first_line(failure)}"
    return OSError(message) if failure.errno is None else OSError(failure.errno, message)


def _umask() -> int:
    """The process's umask, read without setting it where Linux tells it (setting it, even for an instant,
    would apply to files other threads make then)."""
    try:
        status = Path("/proc/self/status").read_text()
        return int(next(line.split()[1] for line in status.splitlines() if line.startswith("Umask:")), 8)
    except (OSError, StopIteration, ValueError, IndexError):
        mask = os.umask(0)
        os.umask(mask)
        return mask


def write_text_atomically(path: Path, text: str) -> Path:
    return write_atomically(path, lambda f: f.write(text), mode="w")


def check_writable_folder(folder: Path, what: str) -> None:
    """Refuse, before any work, a folder that cannot be written (or its nearest existing parent, if it is
    still to be made): a file made there and removed, since permission bits do not tell (root, read-only
    mounts). what names the setting, e.g. "out=demos.hdf5"."""
    folder = Path(folder).absolute()
    try:
        existing = next(p for p in (folder, *folder.parents) if p.exists())
    except OSError as e:  # a name too long to look up, say
        raise ValueError(f"{what}: {e.strerror or first_line(e)}") from None
    if not existing.is_dir():
        raise ValueError(f"{what}: {existing} is a file, not a folder to write into")
    try:
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as e:
        raise ValueError(f"{what}: cannot write into {existing} ({e.strerror or first_line(e)})") from None
