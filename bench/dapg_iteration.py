"""Cost of one DAPG iteration against the pure simulation time of its episodes.

For each of --iterations DAPG iterations on door (200 episodes, the paper's
setting) this times (1) the whole iteration: sampling through torchrl's
Collector with the stochastic policy, the NPG/DAPG update and the value fit;
(2) the same number of episodes simulated again with nothing else: the env's
own mujoco.batch.Batch is reset to the model's initial state and stepped with
the recorded controls, frame skip 5, with no policy, no observations, no
TensorDicts. Its randomised model fields (door positions) are those the
Collector drew when the last step ended the episodes, not the episodes' own:
the same kind of episode, for timing, not a replay.
The ratio (1)/(2) is the overhead of everything dexrl adds; the target is 1.3.

    python bench/dapg_iteration.py --iterations 5 [--demos PATH] [--threads 0] [--trajectories 200]
"""

import argparse
import statistics
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import mujoco
import numpy as np
import torch

from released_data import DOOR_DEMOS

from dexrl.config import DemosConfig, EvalSettings, ExperimentConfig
from dexrl.envs import FRAME_SKIP
from dexrl.experiment import Experiment


def pure_simulation_seconds(env, actions: np.ndarray) -> float:
    """Simulate the last batch's recorded actions from the initial state (timing, not a replay)."""
    batch = env.batch
    ctrl = batch.bind("ctrl")
    controls = env._act_mid + np.clip(actions, -1.0, 1.0) * env._act_rng  # (T, N, nu)
    batch.reset(stage=mujoco.mjtStage.mjSTAGE_ACC)
    start = time.perf_counter()
    for t in range(len(controls)):
        ctrl[:] = controls[t]
        batch.step(nstep=FRAME_SKIP)
    return time.perf_counter() - start


def time_calls(obj, name: str) -> list[float]:
    """Wrap obj.name (on this instance) so that each call's wall time is appended to the returned list."""
    seconds, fn = [], getattr(obj, name)

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            seconds.append(time.perf_counter() - start)

    setattr(obj, name, timed)
    return seconds


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--demos", default=str(DOOR_DEMOS))
    parser.add_argument("--threads", type=int, default=0, help="MuJoCo threads (0: all cores)")
    parser.add_argument("--trajectories", type=int, default=200, help="episodes per iteration (the paper: 200)")
    args = parser.parse_args(argv)
    with TemporaryDirectory() as run_dir:
        cfg = ExperimentConfig(demos=DemosConfig(path=args.demos), iterations=args.iterations, threads=args.threads,
                               trajectories_per_iter=args.trajectories, wandb=False, progress=False,
                               eval=EvalSettings(every=0, episodes=1))
        ex = Experiment(cfg, Path(run_dir))
        ex.agent.pretrain()
        parts = {"GAE": (ex.agent, "gae"), "NPG step": (ex.agent.optimizer, "step"),
                 "value fit": (ex.agent.value_fitter, "fit")}
        part_seconds = {name: time_calls(*where) for name, where in parts.items()}
        rows = []
        for k in range(args.iterations):
            start = time.perf_counter()
            batch = ex.sampler.sample()
            sampled = time.perf_counter()
            ex._learning(ex.agent.update, batch)  # as Experiment.run: the update on all the run's cores
            total = time.perf_counter() - start
            actions = batch["action"].transpose(0, 1).double().numpy()
            sim = pure_simulation_seconds(ex.env, actions)
            rows.append((total, sampled - start, total - (sampled - start), sim))
            split = ", ".join(f"{name} {seconds[-1]:.2f} s" for name, seconds in part_seconds.items())
            print(f"iteration {k + 1}: whole {total:.2f} s (sampling {rows[-1][1]:.2f} s, update {rows[-1][2]:.2f} s:"
                  f" {split}), pure simulation {sim:.2f} s, ratio {total / sim:.3f}", flush=True)
    med = [statistics.median(c) for c in zip(*rows)]
    ratios = [r[0] / r[3] for r in rows]
    print("update parts, median: " + ", ".join(f"{name} {statistics.median(seconds):.2f} s"
                                               for name, seconds in part_seconds.items()))
    print(f"\nmedian over {len(rows)} iterations (torch threads: {torch.get_num_threads()} sampling, "
          f"{ex.update_threads} update):")
    print("| whole iteration (s) | sampling (s) | update + value fit (s) | pure simulation (s) | ratio |")
    print("|---|---|---|---|---|")
    print(f"| {med[0]:.2f} | {med[1]:.2f} | {med[2]:.2f} | {med[3]:.2f} | {statistics.median(ratios):.3f} |")


if __name__ == "__main__":
    main()
