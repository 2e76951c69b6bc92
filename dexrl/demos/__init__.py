"""Demonstrations: readers (hand_dapg pickles, dexrl and Minari HDF5), writers, replay, expert generation."""

import hashlib
import logging
from numbers import Real
from pathlib import Path

import numpy as np

from ..envs import TASKS, check_task
from ..envs.model import load_model
from ..envs.variations import Scale, parse_scale
from .hand_dapg import load_hand_dapg_demos
from .minari import DatasetNotFoundError, find_minari_dataset, is_dataset_id
from .store import demo_file_attrs, read_hdf5_episodes, save_demos


def expert_demos_file(task: str) -> str:
    """The file name of a task's expert-made demos (conf/demos/expert.yaml reads <data dir>/<it>)."""
    return f"{task}-expert-v0.hdf5"

LOGGER = logging.getLogger(__name__)
PICKLE_SUFFIXES = (".pickle", ".pkl")
HDF5_SUFFIXES = (".hdf5", ".h5")


def load_demos(path_or_id, task: str, mass_scale: Scale = 1.0, size_scale: Scale = 1.0) -> list[dict]:
    """Demos from a file or a Minari dataset, refused unless their sizes fit the task and their values are finite.

    path_or_id: an existing ``.pickle``/``.pkl`` (hand_dapg demos), an existing
    ``.hdf5``/``.h5`` (a dexrl demo file or a Minari ``main_data.hdf5``), a
    Minari dataset folder, or a Minari dataset id such as ``D4RL/door/human-v2``
    (looked up by :func:`find_minari_dataset`). Each demo's ``init_state_dict``
    keeps qpos, qvel and the task's state keys (None if the source has none).
    """
    task_cls = TASKS[check_task(task)]
    source = str(path_or_id)
    path = Path(path_or_id).expanduser()
    recorded_task = None
    if path.is_dir() and (path / "data" / "main_data.hdf5").is_file():  # a Minari dataset folder
        path = path / "data" / "main_data.hdf5"
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix in PICKLE_SUFFIXES:
            demos = load_hand_dapg_demos(path)
        elif suffix in HDF5_SUFFIXES:
            demos = read_hdf5_episodes(path)
            attrs = demo_file_attrs(path)
            recorded_task = attrs.get("task")
            _warn_of_other_scales(path, attrs, {"mass_scale": mass_scale, "size_scale": size_scale})
        else:
            raise ValueError(f"demo file {path}: unknown kind {suffix or '(no suffix)'!r}; expected a hand_dapg "
                             f"pickle ({', '.join(PICKLE_SUFFIXES)}), an HDF5 file ({', '.join(HDF5_SUFFIXES)}) "
                             f"or a Minari dataset id like D4RL/door/human-v2")
    elif path.exists():
        raise ValueError(f"demo source {path} is a folder without data/main_data.hdf5 (not a Minari dataset)")
    elif is_dataset_id(source):
        path = find_minari_dataset(source)  # messages name the file found
        demos = read_hdf5_episodes(path, what=f"Minari dataset {source} file")
    else:
        where = "" if path.is_absolute() else f" (relative to the current folder, {Path.cwd()})"
        raise FileNotFoundError(f"demo file {path} does not exist{where}")
    if isinstance(recorded_task, str) and recorded_task != task:  # a dexrl file names its task
        obs_dim, act_dim = demos[0]["observations"].shape[1], demos[0]["actions"].shape[1]
        raise ValueError(f"demo file {path} was recorded for task {recorded_task} (observations of size {obs_dim}, "
                         f"actions of size {act_dim}); task {task} expects {task_cls.obs_dim} and {task_cls.act_dim}")
    for i, d in enumerate(demos):
        obs_dim, act_dim = d["observations"].shape[1], d["actions"].shape[1]
        if (obs_dim, act_dim) != (task_cls.obs_dim, task_cls.act_dim):
            which = "" if i == 0 else f" (demo {i})"
            raise ValueError(
                f"demo file {path}{which} has observations of size {obs_dim} and actions of size {act_dim}; "
                f"task {task} expects {task_cls.obs_dim} and {task_cls.act_dim}"
            )
        for key in ("observations", "actions", "rewards"):
            bad = ~np.isfinite(np.asarray(d[key], np.float64).reshape(len(d[key]), -1)).all(1)
            if bad.any():
                raise ValueError(f"demo file {path} (demo {i}) holds non-finite {key} at {int(bad.sum())} step(s), "
                                 f"the first at step {int(bad.argmax())}")
        final = d.get("final_observation")
        if final is not None and not np.isfinite(final).all():
            raise ValueError(f"demo file {path} (demo {i}) holds a non-finite final observation")
    keep = {"qpos", "qvel", *task_cls.state_fields}
    for d in demos:
        if d.get("init_state_dict") is not None:
            d["init_state_dict"] = {k: v for k, v in d["init_state_dict"].items() if k in keep}
    _check_initial_states(demos, path)
    return demos


def _warn_of_other_scales(path: Path, attrs: dict, scales: dict[str, Scale]) -> None:
    """A file that dexrl-demos generate made with a scaled object, used with an object outside that scale."""
    for name, scale in scales.items():
        recorded = attrs.get(name)
        low, high = parse_scale(name, scale)
        if isinstance(recorded, Real) and not low <= recorded <= high:
            LOGGER.warning("demo file %s was recorded with %s=%s, used here with %s=%s: its states and returns are "
                           "another object's", path, name, recorded, name, scale)


def _check_initial_states(demos: list[dict], path) -> None:
    """Each recorded initial state as float arrays, with the same arrays (names, shapes) in every demo that has one:
    a replay starts all demos together, from states stacked key by key."""
    first = None  # (demo index, {key: shape})
    for i, d in enumerate(demos):
        state = d.get("init_state_dict")
        if state is None:
            continue
        for key, value in state.items():
            try:
                state[key] = np.array(value, np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"demo file {path} (demo {i}): its initial state's {key} is not numeric") from None
        shapes = {k: v.shape for k, v in sorted(state.items())}
        if first is None:
            first = (i, shapes)
        elif shapes != first[1]:
            raise ValueError(f"demo file {path} (demo {i}): its initial state holds {_shapes(shapes)}, demo "
                             f"{first[0]}'s {_shapes(first[1])}; every demo must record the same state arrays")


def _shapes(shapes: dict) -> str:
    return ", ".join(f"{k} {tuple(v)}" for k, v in shapes.items()) or "nothing"


def check_replayable(demos: list[dict], source, task: str) -> None:
    """Refuse demos without a whole initial state (qpos, qvel and the task's fields, as in the released
    demos' init_state_dict): their actions cannot be replayed."""
    needed = ["qpos", "qvel", *TASKS[check_task(task)].state_fields]
    missing = [i for i, d in enumerate(demos)
               if not isinstance(d.get("init_state_dict"), dict) or not set(needed) <= d["init_state_dict"].keys()]
    if missing:
        first = demos[missing[0]].get("init_state_dict")
        lacks = [k for k in needed if k not in first] if isinstance(first, dict) else needed
        raise ValueError(f"cannot replay {source}: {len(missing)} of {len(demos)} demos (first: demo {missing[0]}) "
                         f"record no whole initial state for {task} (demo {missing[0]} lacks {', '.join(lacks)}; "
                         f"expected {', '.join(needed)} in infos or init_state_dict)")
    model = load_model(task)
    for i, demo in enumerate(demos):
        for key, size in (("qpos", model.nq), ("qvel", model.nv)):
            if np.shape(demo["init_state_dict"][key]) != (size,):
                raise ValueError(f"cannot replay {source}: demo {i}'s recorded {key} has shape "
                                 f"{np.shape(demo['init_state_dict'][key])}, {task}'s model has {size} values")


def demos_fingerprint(demos: list[dict]) -> str:
    """The SHA-256 of what training reads of the demos: each one's observations, actions, rewards and recorded
    initial state, as float64 (not what else a loader passes on, such as an HDF5 file's termination flags), so
    that a resumed run can check it goes on with the demos it started with, from any file that holds them."""
    digest = hashlib.sha256()
    for i, demo in enumerate(demos):
        state = demo.get("init_state_dict") or {}
        arrays = [(key, demo[key]) for key in ("observations", "actions", "rewards")]
        for name, value in arrays + [(f"init_state_dict/{key}", state[key]) for key in sorted(state)]:
            array = np.ascontiguousarray(value, np.float64)
            digest.update(f"{i}/{name}:{array.shape};".encode())
            digest.update(array.tobytes())
    return digest.hexdigest()


__all__ = [
    "DatasetNotFoundError",
    "check_replayable",
    "demos_fingerprint",
    "demo_file_attrs",
    "expert_demos_file",
    "find_minari_dataset",
    "is_dataset_id",
    "load_demos",
    "load_hand_dapg_demos",
    "read_hdf5_episodes",
    "save_demos",
]
