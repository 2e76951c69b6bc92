"""Load the hand_dapg demonstration pickles (e.g. ``door-v0_demos.pickle``).

Only numpy globals are allowed while unpickling (see :mod:`dexrl._safe_pickle`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dexrl._safe_pickle import NUMPY_GLOBALS, ForbiddenGlobalError, PickleLoadError, load_restricted

__all__ = ["load_hand_dapg_demos"]


def load_hand_dapg_demos(path: str | Path) -> list[dict[str, Any]]:
    """Read a hand_dapg demo pickle: a list of trajectories.

    Each trajectory is a dict with ``observations`` (T, obs_dim) float64, ``actions``
    (T, act_dim) float64, ``rewards`` (T,) float64 and ``init_state_dict`` (dict of
    numpy arrays). Raises FileNotFoundError if missing, ValueError if the file is
    corrupt, truncated, or not laid out like this.
    """
    path = Path(path)
    try:
        demos = load_restricted(path, NUMPY_GLOBALS, encoding="latin1", what="hand_dapg demo pickle")
    except ForbiddenGlobalError as e:
        if e.module.startswith("mjrl."):  # a released policy (mjrl.policies.gaussian_mlp.MLP) given as demos
            raise PickleLoadError(f"{path} is an mjrl pickle ({e.module}.{e.name}), not demonstrations: a policy "
                                  "goes to policy= (dexrl-eval, dexrl-demos generate)") from None
        raise

    def bad(expected: str) -> PickleLoadError:
        return PickleLoadError(f"{path}: not a hand_dapg demo pickle: expected {expected}")

    if not isinstance(demos, list) or not demos:
        raise bad(f"a non-empty list of trajectories, found {type(demos).__name__}")
    obs_dim = act_dim = None
    out = []
    for i, traj in enumerate(demos):
        where = f"demo {i}"
        if not isinstance(traj, dict):
            raise bad(f"{where} to be a dict, found {type(traj).__name__}")
        missing = {"observations", "actions", "rewards", "init_state_dict"} - traj.keys()
        if missing:
            raise bad(f"{where} to have keys {sorted(missing)} as well, found {sorted(map(str, traj))}")
        obs, act, rew = (_float_array(traj[k]) for k in ("observations", "actions", "rewards"))
        found = ", ".join(f"{k} {_describe(traj[k])}" for k in ("observations", "actions", "rewards"))
        if obs is None or obs.ndim != 2 or act is None or act.ndim != 2:
            raise bad(f"{where}: 2-d numeric observations and actions, found {found}")
        if rew is None or rew.shape != (len(obs),) or len(act) != len(obs) or not len(obs):
            raise bad(f"{where}: non-empty observations, actions and rewards of the same length, found {found}")
        if obs_dim is None:
            obs_dim, act_dim = obs.shape[1], act.shape[1]
        if (obs.shape[1], act.shape[1]) != (obs_dim, act_dim):
            raise bad(f"{where}: obs/act sizes {obs_dim}/{act_dim} like demo 0, found {obs.shape[1]}/{act.shape[1]}")
        init = traj["init_state_dict"]
        if not isinstance(init, dict) or not all(isinstance(v, np.ndarray) for v in init.values()):
            kinds = {k: type(v).__name__ for k, v in init.items()} if isinstance(init, dict) else type(init).__name__
            raise bad(f"{where}: init_state_dict to be a dict of numpy arrays, found {kinds}")
        out.append({**traj, "observations": obs, "actions": act, "rewards": rew})
    return out


def _describe(x: Any) -> str:
    """An array's shape and dtype, or what else x is, for an error message."""
    return f"{x.shape} {x.dtype}" if isinstance(x, np.ndarray) else type(x).__name__


def _float_array(x: Any) -> np.ndarray | None:
    if not isinstance(x, np.ndarray) or x.dtype.kind not in "fiu":
        return None
    return np.asarray(x, dtype=np.float64)
