"""dexrl's demo files: one HDF5 file in Minari's episode layout.

A dexrl demo file is laid out like a Minari dataset's ``data/main_data.hdf5``,
so offline-RL tools that read Minari HDF5 episodes read it, and one reader
(:func:`read_hdf5_episodes`) serves both dexrl files and Minari datasets.

Layout (format ``dexrl-demos``, version 1)::

    /                       attrs: format="dexrl-demos", format_version=1, task, obs_dim,
                            act_dim, total_steps, total_episodes, plus user metadata
    /episode_<i>            attrs: id=i, total_steps=T, final_observation_recorded (bool)
        observations        (T+1, obs_dim) float64: every observation, then the one after the last step
        actions             (T, act_dim) float64: as sent to the env (unclipped)
        rewards             (T,) float64
        terminations        (T,) bool
        truncations         (T,) bool
        infos/<key>         (1, ...) float64: the initial state (qpos, qvel, task state keys)

A demo whose final observation is unknown (e.g. a hand_dapg pickle) gets its
last observation repeated in row T and ``final_observation_recorded=False``.

In memory a demo is a dict: ``observations`` (T, obs_dim), ``actions`` (T,
act_dim), ``rewards`` (T,), ``terminations`` and ``truncations`` (T,) bool,
``init_state_dict`` (dict of arrays, or None if the file has no initial state)
and, when the file records it, ``final_observation`` (obs_dim,).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._atomic import write_atomically
from .._errors import one_line
from ..envs import TASKS, check_task

__all__ = ["FORMAT", "FORMAT_VERSION", "demo_file_attrs", "read_hdf5_episodes", "save_demos"]

FORMAT = "dexrl-demos"
FORMAT_VERSION = 1
_EPISODE = re.compile(r"^episode_(\d+)$")
_OPTIONS_STATE = "options/initial_state_dict/"  # Minari flattens reset options into episode attrs


# -- writing --------------------------------------------------------------------
def save_demos(path, demos: list[dict], task: str, metadata: dict | None = None) -> Path:
    """Write demos to one HDF5 file at path (parent folders made); returns the path."""
    task_cls = TASKS[check_task(task)]
    path = Path(path)
    if not demos:
        raise ValueError(f"no demos to write to {path}")
    episodes = [_episode_arrays(d, i, task_cls) for i, d in enumerate(demos)]
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(file) -> None:
        with h5py.File(file, "w", track_order=True) as f:
            for key, value in (metadata or {}).items():
                f.attrs[key] = _attr(value)
            f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION, task=task, obs_dim=task_cls.obs_dim,
                           act_dim=task_cls.act_dim, total_steps=sum(len(e["actions"]) for e in episodes),
                           total_episodes=len(episodes))
            for i, e in enumerate(episodes):
                g = f.create_group(f"episode_{i}")
                g.attrs.update(id=i, total_steps=len(e["actions"]), final_observation_recorded=e.pop("recorded"))
                infos = g.create_group("infos")
                for key, value in e.pop("init").items():
                    infos.create_dataset(key, data=value[None])
                for key, value in e.items():
                    g.create_dataset(key, data=value)

    return write_atomically(path, write, mode="w+b")  # HDF5 reads back what it writes


def _episode_arrays(demo: dict, i: int, task_cls) -> dict[str, Any]:
    where = f"demo {i}"
    obs = np.asarray(demo["observations"], np.float64)
    act = np.asarray(demo["actions"], np.float64)
    rew = np.asarray(demo["rewards"], np.float64)
    t = len(act)
    if obs.shape != (t, task_cls.obs_dim) or act.shape != (t, task_cls.act_dim) or rew.shape != (t,) or not t:
        raise ValueError(f"{where}: expected observations (T, {task_cls.obs_dim}), actions (T, {task_cls.act_dim}) "
                         f"and rewards (T,) with T >= 1; got {obs.shape}, {act.shape}, {rew.shape}")
    final = demo.get("final_observation")
    recorded = final is not None
    final = obs[-1] if final is None else np.asarray(final, np.float64)
    if final.shape not in ((task_cls.obs_dim,), (1, task_cls.obs_dim)):
        raise ValueError(f"{where}: expected a final_observation of size {task_cls.obs_dim}; got shape {final.shape}")
    term = np.zeros(t, bool) if demo.get("terminations") is None else np.asarray(demo["terminations"], bool)
    trunc = demo.get("truncations")
    if trunc is None and term.shape == (t,):  # a recording that stopped without the task ending it
        trunc = np.zeros(t, bool)
        trunc[-1] = not term[-1]
    trunc = np.asarray(trunc, bool)
    if term.shape != (t,) or trunc.shape != (t,):
        got = f"{term.shape} and {trunc.shape}" if demo.get("truncations") is not None else f"{term.shape}"
        raise ValueError(f"{where}: terminations and truncations must have shape ({t},); got {got}")
    final = final.reshape(task_cls.obs_dim)
    init = demo.get("init_state_dict") or {}
    init = {k: np.asarray(v, np.float64) for k, v in init.items()}
    return {"observations": np.concatenate([obs, final[None]]), "actions": act, "rewards": rew,
            "terminations": term, "truncations": trunc, "init": init, "recorded": recorded}


def _attr(value):
    if isinstance(value, (str, bool, int, float, np.number, np.bool_)):
        return value
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return value
    return json.dumps(value, default=str)


# -- reading --------------------------------------------------------------------
def demo_file_attrs(path) -> dict:
    """The file-level attributes (format, task, sizes, metadata) of an HDF5 demo file."""
    path = Path(path)
    with _open(path) as f:
        try:
            return {k: _plain(v) for k, v in f.attrs.items()}
        except (OSError, RuntimeError, KeyError, TypeError) as e:  # a damaged attribute
            raise ValueError(f"demo file {path} is damaged: {one_line(e)}") from None


def read_hdf5_episodes(path, what: str = "demo file") -> list[dict]:
    """Every ``episode_<i>`` group of a Minari-layout HDF5 file, in index order, as demo dicts.

    Raises FileNotFoundError if missing and ValueError naming the file if it is
    not HDF5, damaged, empty, or its episodes are not laid out as above.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")
    with _open(path, what) as f:
        try:
            names = sorted((int(m.group(1)), k) for k in f if (m := _EPISODE.match(k)))
            if not names:
                raise ValueError(f"{what} {path} holds no episodes (no episode_<i> groups)")
            return [_read_episode(f[k], f"{what} {path}, {k}") for _, k in names]
        except (OSError, RuntimeError, KeyError, TypeError) as e:  # damaged inside: h5py's message, one line
            raise ValueError(f"{what} {path} is damaged: {one_line(e)}") from None


def _open(path: Path, what: str = "demo file") -> h5py.File:
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise ValueError(f"{what} {path} is not a readable HDF5 file (corrupt, truncated or another format): "
                         f"{one_line(e)}") from None


def _read_episode(g, where: str) -> dict:
    def bad(expected: str) -> ValueError:
        return ValueError(f"{where}: expected {expected}")

    if not isinstance(g, h5py.Group):
        raise bad("a group")
    missing = [k for k in ("observations", "actions", "rewards") if k not in g]
    if missing:
        raise bad(f"datasets {missing}")
    if not all(isinstance(g[k], h5py.Dataset) for k in ("observations", "actions", "rewards")):
        raise bad("observations, actions and rewards as flat arrays (dict or tuple spaces are not supported)")
    obs, act, rew = (_numeric(g[k], where, k) for k in ("observations", "actions", "rewards"))
    t = len(act)
    if act.ndim != 2 or obs.ndim != 2 or not t:
        raise bad(f"2-d observations and actions with at least one step; got {obs.shape} and {act.shape}")
    if rew.shape != (t,):
        raise bad(f"rewards of shape ({t},) like the actions, got {rew.shape}")
    if len(obs) not in (t, t + 1):
        raise bad(f"{t + 1} observations (one more than the {t} actions), got {len(obs)}")
    demo: dict[str, Any] = {"observations": obs[:t], "actions": act, "rewards": rew}
    recorded = bool(g.attrs.get("final_observation_recorded", True))
    if len(obs) == t + 1 and recorded:
        demo["final_observation"] = obs[t]
    for key in ("terminations", "truncations"):
        flags = np.zeros(t, bool) if key not in g else np.asarray(g[key][()]).astype(bool).reshape(-1)
        if flags.shape != (t,):
            raise bad(f"{key} of shape ({t},), got {flags.shape}")
        demo[key] = flags
    demo["init_state_dict"] = _initial_state(g, t)
    return demo


def _numeric(ds, where: str, key: str) -> np.ndarray:
    if ds.dtype.kind not in "biuf":
        raise ValueError(f"{where}: {key} must be numeric, found dtype {ds.dtype}")
    return np.asarray(ds[()], np.float64)


def _initial_state(g, t: int) -> dict[str, np.ndarray] | None:
    """qpos, qvel and the other state arrays at reset, or None if the episode has none.

    From the reset options Minari keeps in the episode's attrs, else from the
    first row of each per-step (T+1 rows) or one-row array in infos (subgroups
    searched too; the shallowest key wins).
    """
    state = {k[len(_OPTIONS_STATE):]: np.asarray(v, np.float64) for k, v in g.attrs.items()
             if k.startswith(_OPTIONS_STATE) and "/" not in k[len(_OPTIONS_STATE):]
             and np.asarray(v).dtype.kind in "biuf"}
    if {"qpos", "qvel"} <= state.keys():
        return state
    state = {}
    infos = g.get("infos")
    groups = [infos] if isinstance(infos, h5py.Group) else []
    while groups:
        nxt = []
        for grp in groups:
            for key, item in grp.items():
                if isinstance(item, h5py.Group):
                    nxt.append(item)
                elif (isinstance(item, h5py.Dataset) and key not in state and item.dtype.kind in "biuf"
                      and item.ndim >= 1 and len(item) in (1, t + 1)):  # a dangling link is None
                    state[key] = np.asarray(item[0], np.float64)  # infos with T rows start after step 1: unusable
        groups = nxt
    return state if {"qpos", "qvel"} <= state.keys() else None


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v
