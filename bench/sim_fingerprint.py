"""A fingerprint of each task's simulation, to tell whether two installs simulate alike.

Rolls out the released expert policy (../shared/demos/hand_dapg/policies) with
seeded uniform action noise for one horizon in 8 simulations per task, and
prints an MD5 of every observation along the way, with the mujoco version.
Two installs that print the same line for a task step it identically; the
numbers in docs/results.md were made with the versions in constraints.txt.
The same install can print other lines on another CPU model (float rounding
of torch's kernels, which run the policy, and perhaps of MuJoCo's);
``--no-policy`` drives the simulations with seeded uniform actions from numpy
instead, so that its lines depend on MuJoCo alone.

    python bench/sim_fingerprint.py            # one line per task: mujoco version, task, fingerprint
"""

import argparse
import hashlib
from pathlib import Path

import mujoco
import numpy as np
import torch

from released_data import POLICIES

from dexrl.envs import TASKS, make_env
from dexrl.policies import load_policy


def fingerprint(task: str, policies: Path | None, num_envs: int = 8, noise: float = 0.1) -> str:
    """policies=None: uniform actions in [-1, 1] from a seeded numpy generator, no torch arithmetic."""
    env = make_env(task, num_envs=num_envs, seed=0, threads=1)
    if policies is None:
        uniform = np.random.default_rng(0)

        def act(observation: torch.Tensor) -> torch.Tensor:
            return torch.from_numpy(uniform.uniform(-1, 1, (num_envs, env.task.act_dim)).astype(np.float32))
    else:
        net = load_policy(policies / f"{task}-v0.pickle", env.task.obs_dim, env.task.act_dim)
        generator = torch.Generator().manual_seed(0)

        def act(observation: torch.Tensor) -> torch.Tensor:
            with torch.no_grad():
                mean, _ = net(observation)  # an mjrl policy loads as a Gaussian MLP: (mean, std)
            return (mean + noise * (torch.rand(mean.shape, generator=generator) * 2 - 1)).clamp(-1, 1)
    digest = hashlib.md5()
    td = env.reset()
    for _ in range(env.task.horizon):
        td["action"] = act(td["observation"])
        out, td = env.step_and_maybe_reset(td)
        digest.update(out["next", "observation"].numpy().tobytes())
    return digest.hexdigest()[:12]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policies", type=Path, default=POLICIES)
    parser.add_argument("--no-policy", action="store_true", help="seeded uniform actions instead of the experts")
    args = parser.parse_args()
    policies, kind = (None, " actions=uniform") if args.no_policy else (args.policies, "")
    for task in TASKS:
        print(f"mujoco={mujoco.__version__} task={task}{kind} fingerprint={fingerprint(task, policies)}", flush=True)


if __name__ == "__main__":
    main()
