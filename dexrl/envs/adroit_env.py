"""AdroitEnv: num_envs ADROIT simulations in one TorchRL environment.

All simulations live in one `mujoco.batch.Batch`, which steps them on MuJoCo's
own thread pool (C threads, no GIL) and exposes every simulation's fields as one
(num_envs, ...) array. Observations, rewards and goal flags are computed by the
task as vectorised numpy over those arrays, so the step has no per-simulation
Python. The model fields a reset writes (the task's randomised ones and, with
variations, the object's mass and size) are expanded per simulation.

Each step's output carries, besides observation/reward/done flags:
``goal_achieved`` (goal holds at this step), ``goal_steps`` (running count in
this episode), ``success`` (goal_steps above the task's threshold: the released
code's ``evaluate_success`` read at any step), ``step_count``,
``invalid_action`` (the action had a NaN/inf: the zero action applied, i.e.
each actuator at the middle of its range, and the episode truncated) and
``unstable`` (MuJoCo warned of a diverging state and restarted the simulation,
or the state went non-finite: episode terminated, so nothing bootstraps from
it). Finished simulations are reset by TorchRL's partial reset with fresh
randomisation from their own generators.
"""

from typing import Optional

import mujoco
import numpy as np
import torch
from mujoco.batch import Batch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .model import load_model
from .tasks import TASKS, SimArrays
from .variations import FIELDS as SCALED_FIELDS, ObjectScaling, Scale, parse_scale

FRAME_SKIP = 5
REWARDS = ("shaped", "sparse")
_DIVERGENCE = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                mujoco.mjtWarning.mjWARN_BADQVEL)]


def check_task(task: str) -> str:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    return task


def check_scales(task: str, mass_scale: Scale = 1.0, size_scale: Scale = 1.0,
                 names: tuple[str, str] = ("mass_scale", "size_scale")) -> None:
    """Refuse a mass or size scale that is malformed, or a size scale for a task that has none.

    names: the two settings as the message calls them (e.g. a config's keys, "task.mass_scale").
    """
    parse_scale(names[0], mass_scale)
    sizes = parse_scale(names[1], size_scale)
    refused = TASKS[check_task(task)].size_scale_refused
    if refused and sizes != (1.0, 1.0):
        raise ValueError(f"{names[1]} must be 1 for {task}, got {size_scale!r}: {refused} ({names[0]} works)")


class AdroitEnv(EnvBase):
    """One ADROIT task, num_envs independent simulations, batch_size [num_envs]."""

    def __init__(
        self,
        task: str,
        num_envs: int = 1,
        reward: str = "shaped",
        seed: Optional[int] = None,
        mass_scale: Scale = 1.0,
        size_scale: Scale = 1.0,
        threads: int = 0,
    ):
        check_task(task)
        check_scales(task, mass_scale, size_scale)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if reward not in REWARDS:
            raise ValueError(f"unknown reward {reward!r}; valid rewards: {', '.join(REWARDS)}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 0:
            raise ValueError(f"threads must be an integer >= 0 (0: all cores), got {threads!r}")
        num_envs = int(num_envs)
        super().__init__(batch_size=torch.Size([num_envs]), device="cpu")
        self.task_name, self.reward_type, self.num_envs = task, reward, num_envs
        self.options = {"mass_scale": mass_scale, "size_scale": size_scale, "threads": int(threads)}  # a twin's
        model = load_model(task)
        self.task = TASKS[task](model)
        self.scaling = ObjectScaling(model, self.task.object_body, mass_scale, size_scale,
                                     self.task.object_rest_height)
        self.batch = Batch(model, num_envs, nthread=int(threads))

        self._sim = SimArrays(**{f: self.batch.bind(f) for f in SimArrays.__dataclass_fields__})
        self._ctrl = self.batch.bind("ctrl")
        fields = [f for f, *_ in self.task.randomisation] + [f for f, _ in self.task.state_fields.values()]
        fields += SCALED_FIELDS if self.scaling.active else ()
        self._fields = {f: self.batch.expand(f) for f in dict.fromkeys(fields)}  # the fields resets write
        lo, hi = model.actuator_ctrlrange.T
        self._act_mid, self._act_rng = (lo + hi) / 2.0, (hi - lo) / 2.0
        self._draws = len(self.task.randomisation) + ObjectScaling.draws

        self.goal_steps = np.zeros(num_envs, np.int64)
        self.step_count = np.zeros(num_envs, np.int64)
        self.mass_scales, self.size_scales = np.ones(num_envs), np.ones(num_envs)
        self._make_specs()
        self._rngs: list[np.random.Generator] = []
        self.set_seed(seed)

    @property
    def horizon(self) -> int:
        return self.task.horizon

    @property
    def actuator_half_range(self) -> np.ndarray:
        """(act_dim,) each actuator's half control range, in its own units: a normalized action of 1 moves it this far
        from the middle of its range."""
        return self._act_rng.copy()

    def _make_specs(self) -> None:
        n, shape = self.num_envs, (self.num_envs, 1)
        flag = lambda: Categorical(2, shape=shape, dtype=torch.bool)  # noqa: E731
        count = lambda: Unbounded(shape=shape, dtype=torch.int64)  # noqa: E731
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, self.task.obs_dim), dtype=torch.float32),
            goal_achieved=flag(), goal_steps=count(), success=flag(), step_count=count(),
            invalid_action=flag(), unstable=flag(), shape=(n,),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, self.task.act_dim), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=shape, dtype=torch.float32)
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(n,))

    # -- seeding ---------------------------------------------------------------
    def _set_seed(self, seed: Optional[int]) -> Optional[int]:
        """One generator per simulation, spawned from the seed: a seed fixes every episode."""
        children = np.random.SeedSequence(seed).spawn(self.num_envs)
        self._rngs = [np.random.default_rng(s) for s in children]
        return seed

    def rng_state(self) -> list[dict]:
        return [r.bit_generator.state for r in self._rngs]

    def skip_reset_draws(self, resets: int = 1) -> None:
        """Move every simulation's generator on by `resets` resets' draws, as if each had been reset that often."""
        for r in self._rngs:
            r.random(self._draws * resets)

    def set_rng_state(self, states: list[dict]) -> None:
        if len(states) != self.num_envs:
            raise ValueError(f"rng state for {len(states)} simulations, env has {self.num_envs}")
        for r, s in zip(self._rngs, states):
            r.bit_generator.state = s

    # -- reset -----------------------------------------------------------------
    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).numpy()
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        if len(ids):
            self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
            u = np.stack([self._rngs[i].random(self._draws) for i in ids])
            k = len(self.task.randomisation)
            self.task.randomise(self._fields, ids, u[:, :k])
            self._scale_objects(ids, u[:, k:])
            self.batch.forward(ids)
            self.goal_steps[ids] = 0
            self.step_count[ids] = 0
        return self._output(np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool), stepped=False)

    def _scale_objects(self, ids: np.ndarray, u: np.ndarray) -> None:
        """Draw the object's mass and size scales of simulations ids from u (len(ids), 2) in [0, 1)."""
        if self.scaling.active:
            self.mass_scales[ids], self.size_scales[ids] = self.scaling.apply(self._fields, ids, u)
            self.batch.set_const(ids)

    def reset_to_state(self, qpos: np.ndarray, qvel: np.ndarray, **fields: np.ndarray) -> TensorDictBase:
        """Start every simulation from a recorded state (qpos, qvel and the task's model fields).

        The keyword names are the task's recorded-state keys (door: door_body_pos;
        hammer: board_pos; pen: desired_orien; relocate: obj_pos, target_pos), as
        in the released demonstrations' ``init_state_dict``, and all are required, as
        by the released env's set_env_state; keys that follow from those (hammer:
        target_pos; relocate: hand_qpos, palm_pos) are accepted and not read.
        Each value is one state for all simulations or one row per simulation; a
        missing key, a wrong shape, a non-finite value or a state that MuJoCo's
        forward pass flags as diverging (huge qpos or qvel) is refused; a state that
        goes unstable only when stepped is flagged by the step, as any other. The
        object's scales are drawn as at a reset, and with scaling on, its height is
        the one a reset gives it at that size, not the recorded one (relocate's ball
        on the table: a state recorded at another size, or at a scaled size, would
        put it in the table or above it).
        """
        n, model, task = self.num_envs, self.batch.model, self.task
        unknown = set(fields) - set(task.state_fields) - set(task.derived_state_keys)
        if unknown:
            derived = f" (and, not read, {', '.join(task.derived_state_keys)})" if task.derived_state_keys else ""
            raise ValueError(f"{self.task_name} has no state field(s) {sorted(unknown)}; expected "
                             f"{', '.join(task.state_fields)}{derived}")
        missing = [key for key in task.state_fields if key not in fields]
        if missing:
            raise ValueError(f"{self.task_name}: a recorded state needs {', '.join(missing)} besides qpos and qvel "
                             f"(the task's model fields that each reset draws)")
        qpos, qvel = self._state_value("qpos", qpos, (model.nq,)), self._state_value("qvel", qvel, (model.nv,))
        values = {}
        for key, (field, name) in task.state_fields.items():
            shape = getattr(model, field).shape[1:]
            values[field, task.element(field, name)] = self._state_value(key, fields[key], shape)
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._sim.qpos[:] = qpos
        self._sim.qvel[:] = qvel
        for (field, index), value in values.items():
            self._fields[field][:, index] = value
        if self.scaling.active:  # drawn only then, so that the generators' streams do not move otherwise
            self._scale_objects(np.arange(n), np.stack([r.random(ObjectScaling.draws) for r in self._rngs]))
        warnings = self._divergence_warnings()
        self.batch.forward()
        diverged = np.flatnonzero(self._divergence_warnings() > warnings)
        if len(diverged):
            raise ValueError(f"{self.task_name}: MuJoCo cannot simulate the recorded state of simulation(s) "
                             f"{diverged.tolist()} (it warned of a diverging state and reset them)")
        self.goal_steps[:] = 0
        self.step_count[:] = 0
        return self._output(np.zeros(n, bool), np.zeros(n, bool), stepped=False)

    def recorded_states(self) -> list[dict]:
        """Each simulation's current state as reset_to_state takes it (the released demos' init_state_dict):
        qpos, qvel and the task's recorded-state keys."""
        qpos, qvel = np.array(self._sim.qpos, np.float64), np.array(self._sim.qvel, np.float64)
        fields = {key: np.array(self._fields[field][:, self.task.element(field, name)], np.float64)
                  for key, (field, name) in self.task.state_fields.items()}
        return [{"qpos": qpos[i], "qvel": qvel[i], **{k: v[i] for k, v in fields.items()}}
                for i in range(self.num_envs)]

    def _state_value(self, key: str, value, shape: tuple) -> np.ndarray:
        """A recorded state's value as (num_envs, *shape), refused by name if malformed."""
        value = np.asarray(value, dtype=np.float64)
        rows = (self.num_envs, *shape)
        if value.shape not in (tuple(shape), rows):
            raise ValueError(f"{self.task_name}: recorded state {key} must have shape {tuple(shape)} or {rows} "
                             f"(one per simulation), got {value.shape}")
        if not np.isfinite(value).all():
            raise ValueError(f"{self.task_name}: recorded state {key} has non-finite values")
        return np.broadcast_to(value, rows)

    # -- step ------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        expected = (self.num_envs, self.task.act_dim)
        if tuple(action.shape) != expected:
            raise ValueError(f"{self.task_name}: action must have shape {expected} "
                             f"(num_envs, action dim), got {tuple(action.shape)}")
        a = action.detach().to("cpu", torch.float64).numpy()
        invalid = ~np.isfinite(a).all(1)
        if invalid.any():
            a = np.where(invalid[:, None], 0.0, a)
        self._ctrl[:] = self._act_mid + np.clip(a, -1.0, 1.0) * self._act_rng
        # MuJoCo resets a diverged simulation itself, clearing its warnings before it counts this one:
        # counted from zero, a simulation that diverges again before any env reset is still seen
        self.batch.warning[:, _DIVERGENCE, 1] = 0
        self.batch.step(nstep=FRAME_SKIP)
        unstable = self._divergence_warnings() > 0
        unstable |= ~(np.isfinite(self._sim.qpos).all(1) & np.isfinite(self._sim.qvel).all(1))
        self.step_count += 1
        return self._output(invalid, unstable)

    def _divergence_warnings(self) -> np.ndarray:
        """Each simulation's count of MuJoCo's diverging-state warnings so far."""
        return self.batch.warning[:, _DIVERGENCE, 1].sum(1)

    def _output(self, invalid: np.ndarray, unstable: np.ndarray, stepped: bool = True) -> TensorDictBase:
        """The step's TensorDict; after a reset (stepped=False) nothing is counted or done."""
        n = self.num_envs
        col = lambda x: torch.from_numpy(np.ascontiguousarray(x)).reshape(n, 1)  # noqa: E731
        out = {"observation": torch.from_numpy(self.task.observe(self._sim).astype(np.float32))}
        if stepped:
            outcome = self.task.evaluate(self._sim, self.size_scales)
            goal = outcome.goal
            self.goal_steps += goal
            # MuJoCo restarted an unstable simulation: its next observation is no successor, nothing to bootstrap
            terminated = outcome.dropped | unstable
            truncated = (self.step_count >= self.task.horizon) | invalid
            reward = outcome.shaped_reward if self.reward_type == "shaped" else goal.astype(np.float64)
            out["reward"] = col(reward.astype(np.float32))
        else:
            goal = terminated = truncated = np.zeros(n, bool)
        out.update(
            done=col(terminated | truncated), terminated=col(terminated), truncated=col(truncated),
            goal_achieved=col(goal), goal_steps=col(self.goal_steps.copy()),
            success=col(self.goal_steps > self.task.success_steps), step_count=col(self.step_count.copy()),
            invalid_action=col(invalid), unstable=col(unstable),
        )
        return TensorDict(out, batch_size=self.batch_size)

    # -- rendering -------------------------------------------------------------
    def sim_model_data(self, sim: int = 0, model: Optional[mujoco.MjModel] = None
                       ) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Simulation sim's model and forwarded data, e.g. for mujoco.Renderer. model: its model from an
        earlier call, reused (a copy of the whole model each time costs more than the data; it changes
        only at a reset)."""
        model = self.batch.get_model(sim) if model is None else model
        data = self.batch.get_data(sim)
        mujoco.mj_forward(model, data)
        return model, data
