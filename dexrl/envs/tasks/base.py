"""What every ADROIT task defines, as vectorised functions over a batch.

A task reads the batch's live arrays (one row per simulation) and returns one
row per simulation: no per-simulation Python in the step.
"""

from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np


@dataclass(frozen=True)
class SimArrays:
    """Live (num_envs, ...) views of the batch's MjData fields."""

    qpos: np.ndarray
    qvel: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray
    site_xpos: np.ndarray
    sensordata: np.ndarray


@dataclass(frozen=True)
class Outcome:
    """Per-simulation result of one step: shaped reward, goal flag, drop flag."""

    shaped_reward: np.ndarray
    goal: np.ndarray
    dropped: np.ndarray


def norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt((x * x).sum(-1))


class Task:
    name: ClassVar[str]
    horizon: ClassVar[int]
    success_steps: ClassVar[int]  # an episode succeeds with more goal steps than this
    obs_dim: ClassVar[int]
    act_dim: ClassVar[int]
    object_body: ClassVar[str]  # the manipulated object, for mass/size variations
    object_rest_height: ClassVar[float] = 0.0  # its body origin's height above the surface it starts on (0: none)
    size_scale_refused: ClassVar[str] = ""  # why the object's size cannot be scaled alone ("": it can)
    randomisation: ClassVar[tuple[tuple[str, str, int, float, float], ...]]
    # each entry: (model field, object name, component, low, high), drawn uniformly
    # at every reset; "body_quat" entries are Euler angles handled by the task
    state_fields: ClassVar[dict[str, tuple[str, str]]] = {}
    # extra keys of a recorded initial state -> (model field, object name)
    derived_state_keys: ClassVar[tuple[str, ...]] = ()
    # keys the released env records in a state but does not read back (they follow from the others)

    def __init__(self, model: mujoco.MjModel):
        self.model = model

    def body(self, name: str) -> int:
        return self.model.body(name).id

    def site(self, name: str) -> int:
        return self.model.site(name).id

    def element(self, field: str, name: str) -> int:
        """The row of body or site `name` in a model field (body_* or site_*)."""
        return self.body(name) if field.startswith("body") else self.site(name)

    def randomise(self, fields: dict[str, np.ndarray], ids: np.ndarray, u: np.ndarray) -> None:
        """Write this reset's draws u (len(ids), n) into the per-simulation model fields."""
        for k, (field, obj, comp, lo, hi) in enumerate(self.randomisation):
            fields[field][ids, self.element(field, obj), comp] = lo + (hi - lo) * u[:, k]

    def observe(self, sim: SimArrays) -> np.ndarray:
        raise NotImplementedError

    def evaluate(self, sim: SimArrays, size: np.ndarray) -> Outcome:
        """The step's outcome; size is each simulation's object size scale (1: as modelled)."""
        raise NotImplementedError
