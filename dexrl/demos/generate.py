"""Expert demonstrations: a policy's mean action with the paper's uniform action noise.

The paper recorded its demonstrations with uniform noise in [-0.1, 0.1] rad
added to the actuators at each step, to widen the states they cover (and made
pen's with an RL expert). ``noise_units="actuator"`` (default) does that: the
noise U[-noise, noise] is in each actuator's own units (rad for the hinges, m
for the arm's slides on door and relocate) and is added to the normalized
action divided by the actuator's half-range. The paper's "rad" does not say
what the slides get; 0.1 m is the whole half-range of relocate's y slide.
``noise_units="action"`` adds it to the normalized action itself (in [-1, 1]
units), as dexrl did before, so 0.1 is 0.1 rad only for an actuator whose
half-range is 1 rad (the hand's are 0.26-1.0 rad, door's arm rotation 1.5).
The actions recorded are the noisy ones sent to the env, unclipped. Only
successful episodes are kept.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .._atomic import check_writable_folder
from .._errors import first_line
from ..config import GenerateConfig, fixed_scale, refuse_bad_values, seed_check, thread_checks
from ..envs import TASKS, check_task, make_env
from ..policies import load_task_policy
from ..policies.gaussian_mlp import check_sizes
from . import HDF5_SUFFIXES, expert_demos_file, save_demos
from .store import FORMAT, demo_file_attrs

LOGGER = logging.getLogger(__name__)

__all__ = ["NOISE_UNITS", "GenerateResult", "GenerationFailed", "generate", "generate_file", "noise_generator"]

NOISE_UNITS = ("actuator", "action")  # generate()'s noise_units values


class GenerationFailed(RuntimeError):
    """The policy did not succeed often enough within max_attempts episodes."""


def noise_generator(seed: int, num_envs: int) -> np.random.Generator:
    """The action noise's generator: the seed's child after the env's per-simulation ones (children 0 to
    num_envs - 1), so that the noise is drawn apart from every reset."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(num_envs + 1)[-1])


@dataclass(frozen=True)
class GenerateResult:
    demos: list[dict]
    attempted: int  # episodes rolled out, successful or not

    @property
    def returns(self) -> np.ndarray:
        return np.array([d["rewards"].sum() for d in self.demos])


def generate(task: str, policy_net, episodes: int = 25, noise: float = 0.1, seed: int = 0,
             max_attempts: int | None = None, num_envs: int | None = None,
             noise_units: str = "actuator", threads: int = 0, mass_scale: float = 1.0,
             size_scale: float = 1.0) -> GenerateResult:
    """`episodes` successful episodes of the policy's mean action plus U[-noise, noise] action noise
    (in the actuators' units or the normalized action's: ``noise_units``, module docstring).

    policy_net: a dexrl policy module (GaussianMLP, DDPG's DeterministicMLP), or a policy file load_task_policy
    reads (dexrl or mjrl).
    Episodes run from fresh seeded resets to the horizon or the task's
    termination (pen dropped), num_envs at a time (default min(2 * episodes,
    64)) on `threads` MuJoCo threads (0: all cores), with the object's mass and size scaled by the
    given fixed factors (the demos record no per-episode scale to replay), until enough succeed. If
    max_attempts episodes (default 20 * episodes) give fewer than `episodes`
    successes, GenerationFailed (a RuntimeError) is raised. Each demo holds
    observations (T, obs), actions (T, act) as sent, rewards (T,) shaped,
    terminations and truncations (T,), final_observation (obs,) and
    init_state_dict (the state at reset).
    """
    task_cls = TASKS[check_task(task)]
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if max_attempts and not (isinstance(max_attempts, (int, np.integer)) and max_attempts >= episodes):
        raise ValueError(f"max_attempts must be 0 (20 x episodes) or >= episodes ({episodes}): fewer episodes "
                         f"cannot give {episodes} successes, got {max_attempts!r}")
    if not np.isfinite(noise) or noise < 0:
        raise ValueError(f"noise must be a finite number >= 0, got {noise!r}")
    if noise_units not in NOISE_UNITS:
        raise ValueError(f"noise_units must be {' or '.join(NOISE_UNITS)}, got {noise_units!r}")
    if not isinstance(policy_net, torch.nn.Module):
        policy_net = load_task_policy(Path(policy_net), task)
    sizes = (getattr(policy_net, "obs_dim", None), getattr(policy_net, "act_dim", None))  # dexrl's policies
    if None not in sizes:
        check_sizes(f"{type(policy_net).__name__} (given to generate)", *sizes, task_cls.obs_dim, task_cls.act_dim)
    num_envs = int(num_envs or min(2 * episodes, 64))
    max_attempts = int(max_attempts or 20 * episodes)
    env = make_env(task, num_envs=num_envs, reward="shaped", seed=seed, threads=threads, mass_scale=mass_scale,
                   size_scale=size_scale)
    noise_rng = noise_generator(seed, num_envs)
    horizon, n = env.horizon, num_envs
    per_unit = 1.0 / env.actuator_half_range if noise_units == "actuator" else np.ones(task_cls.act_dim)  # -> normalized
    demos: list[dict] = []
    attempted = 0
    while len(demos) < episodes:
        if attempted >= max_attempts:
            raise GenerationFailed(
                f"the policy succeeded on {len(demos)} of {attempted} {task} episodes with noise {noise} "
                f"({noise_units} units) "
                f"(needed {episodes}); raise max_attempts or lower the noise, or check the policy is a {task} expert")
        td = env.reset()
        starts = env.recorded_states()
        obs = np.zeros((horizon + 1, n, task_cls.obs_dim))
        act = np.zeros((horizon, n, task_cls.act_dim))
        rew = np.zeros((horizon, n))
        term, trunc, success = (np.zeros((horizon, n), bool) for _ in range(3))
        ended = np.full(n, -1)  # step at which each episode ended
        for t in range(horizon):
            o = td["observation"]
            obs[t] = o.numpy()
            with torch.no_grad():
                out = policy_net(o)
            mean = out[0] if isinstance(out, tuple) else out  # GaussianMLP gives (loc, scale)
            a = mean + torch.from_numpy(noise_rng.uniform(-noise, noise, mean.shape) * per_unit).to(mean.dtype)
            a = a.to(torch.float32)
            act[t] = a.numpy()
            td = env.step(td.set("action", a))["next"]
            rew[t] = td["reward"][:, 0].numpy()
            term[t], trunc[t] = td["terminated"][:, 0].numpy(), td["truncated"][:, 0].numpy()
            success[t] = td["success"][:, 0].numpy()
            obs[t + 1] = td["observation"].numpy()
            ended[(ended < 0) & td["done"][:, 0].numpy()] = t
            if (ended >= 0).all():
                break
        for i in range(n):
            if attempted >= max_attempts or len(demos) >= episodes:
                break
            attempted += 1
            last = ended[i]
            if not success[last, i]:
                continue
            steps = slice(0, last + 1)
            demos.append({
                "observations": obs[steps, i].copy(), "actions": act[steps, i].copy(),
                "rewards": rew[steps, i].copy(), "terminations": term[steps, i].copy(),
                "truncations": trunc[steps, i].copy(), "final_observation": obs[last + 1, i].copy(),
                "init_state_dict": starts[i],
            })
    return GenerateResult(demos, attempted)


def check_output_file(out: Path) -> None:
    """Refuse, before any rollout, an output path that could not be written as an HDF5 demo file."""
    if out.is_dir():
        raise ValueError(f"out={out} is a folder; expected a file name such as {out / 'demos.hdf5'}")
    if out.suffix.lower() not in HDF5_SUFFIXES:
        raise ValueError(f"out={out}: expected an HDF5 file name ending in {' or '.join(HDF5_SUFFIXES)}")
    check_writable_folder(out.absolute().parent, f"out={out}")
    if out.exists():  # replaced only if it holds demos dexrl-demos wrote: never a user's other file
        try:
            written_here, why = demo_file_attrs(out).get("format") == FORMAT, "is not a dexrl demo file"
        except ValueError as e:  # not HDF5, damaged, or not readable
            written_here, why = False, f"cannot be read as a dexrl demo file ({first_line(e)})"
        if not written_here:
            raise ValueError(f"out={out} exists and {why}: dexrl-demos generate replaces only the demos it wrote; "
                             "remove the file or choose another out")


def generate_file(config: GenerateConfig, run_dir: Path) -> tuple[Path, GenerateResult]:
    """dexrl-demos generate: the config checked, the demos generated and written (to config.out, or
    run_dir/<task>-expert-v0.hdf5) with what made them in the file's metadata."""
    refuse_bad_values([*thread_checks(config), seed_check(config.seed)])  # generate() checks the rest
    task = config.task
    task.check()
    why = "demos are made at one fixed scaling, which a replay sets again (the files record no per-episode scale)"
    scales = {"mass_scale": fixed_scale("task.mass_scale", task.mass_scale, why),
              "size_scale": fixed_scale("task.size_scale", task.size_scale, why)}
    out = Path(config.out) if config.out else run_dir / expert_demos_file(task.name)
    check_output_file(out)
    torch.set_num_threads(config.torch_threads)
    try:
        result = generate(task.name, config.policy, config.episodes, config.noise, config.seed,
                          max_attempts=config.max_attempts or None, noise_units=config.noise_units,
                          threads=config.threads, **scales)
    except GenerationFailed as e:  # a user error: the wrong policy, or too much noise
        raise ValueError(str(e)) from None
    metadata = {"source": "dexrl-demos generate", "policy": str(config.policy), "noise": config.noise,
                "noise_units": config.noise_units, "seed": config.seed, "episodes_attempted": result.attempted,
                **scales}
    if out.is_file():  # a run that trained on the demos it holds refuses to resume on these (their SHA-256)
        LOGGER.warning("%s held demos already: replaced by these %d", out, len(result.demos))
    return save_demos(out, result.demos, config.task.name, metadata), result
