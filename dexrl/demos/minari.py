"""Minari datasets (e.g. ``D4RL/door/human-v2``) read from a local folder, no minari package needed.

Minari keeps a dataset at ``<root>/<dataset_id>/data/main_data.hdf5`` (plus
``metadata.json``), one ``episode_<i>`` group per episode with
``observations`` (T+1 rows: the final observation too), ``actions``,
``rewards``, ``terminations``, ``truncations`` and an ``infos`` group. The
D4RL adroit datasets keep the simulator state per step in ``infos`` (qpos,
qvel and the task's state arrays); its first row is the episode's initial
state. The episodes are read by :func:`dexrl.demos.store.read_hdf5_episodes`,
the reader of dexrl's own demo files, which share the layout.
"""

from __future__ import annotations

import importlib
import os
import re
from pathlib import Path

from .._errors import one_line

__all__ = ["DatasetNotFoundError", "dataset_roots", "find_minari_dataset", "is_dataset_id"]

MAIN_FILE = Path("data") / "main_data.hdf5"
_DATASET_ID = re.compile(r"^[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)*-v\d+$")


class DatasetNotFoundError(FileNotFoundError):
    """A Minari dataset neither on disk nor downloadable."""


def is_dataset_id(text: str) -> bool:
    """Whether text looks like a Minari dataset id (``namespace/name-v<N>``)."""
    return bool(_DATASET_ID.match(str(text))) and ".." not in str(text).split("/")


def dataset_roots() -> list[Path]:
    """The folders searched, in order: $DEXRL_DATA_DIR, $MINARI_DATASETS_PATH, ~/.minari/datasets."""
    roots = [os.environ.get(v) for v in ("DEXRL_DATA_DIR", "MINARI_DATASETS_PATH")]
    roots = [Path(r).expanduser() for r in roots if r] + [Path.home() / ".minari" / "datasets"]
    return list(dict.fromkeys(roots))


def _local(dataset_id: str) -> Path | None:
    for root in dataset_roots():
        candidate = root / dataset_id / MAIN_FILE
        if candidate.is_file():
            return candidate
    return None


def find_minari_dataset(dataset_id: str) -> Path:
    """Path of the dataset's main_data.hdf5: found locally, else downloaded with minari if installed.

    Raises DatasetNotFoundError (a FileNotFoundError) naming the id, the
    folders searched and how to get the dataset, when it is not on disk and
    cannot be downloaded (no minari package, no network, unknown id).
    """
    if not is_dataset_id(dataset_id):
        raise ValueError(f"{dataset_id!r} is not a Minari dataset id (like D4RL/door/human-v2)")
    found = _local(dataset_id)
    if found is not None:
        return found
    searched = ", ".join(str(r / dataset_id / MAIN_FILE) for r in dataset_roots())
    how = (f"get it with `pip install \"minari[hf]\"` then `minari download {dataset_id}`, "
           f"or put <root>/{dataset_id}/{MAIN_FILE.as_posix()} under $DEXRL_DATA_DIR=<root>")
    try:
        minari = importlib.import_module("minari")
    except ImportError:
        raise DatasetNotFoundError(f"Minari dataset {dataset_id} not found (looked for {searched}) and the minari "
                                   f"package is not installed to download it; {how}") from None
    try:
        minari.download_dataset(dataset_id)
    except Exception as e:  # no network, no remote extras, unknown id: minari's reason, on one line
        raise DatasetNotFoundError(f"Minari dataset {dataset_id} not found (looked for {searched}) and downloading "
                                   f"it failed ({type(e).__name__}: {one_line(e)}); {how}") from None
    found = _local(dataset_id)
    if found is None:
        raise DatasetNotFoundError(f"Minari dataset {dataset_id}: minari reported a download, but no "
                                   f"{MAIN_FILE.as_posix()} is in {searched} (a non-HDF5 dataset?); {how}")
    return found
