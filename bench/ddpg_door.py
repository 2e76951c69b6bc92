"""DDPG (shaped reward) and DDPGfD (sparse reward, the human door demos) on door for the env-step budget of N DAPG iterations.

The paper's comparison: with N = 50 DAPG iterations of 200 episodes of 200
steps (2 M env steps), neither DDPG nor DDPGfD learns door. Each run is one
`dexrl` training run with the same iteration unit (trajectories_per_iter
episodes), so its curves line up with DAPG's in dexrl-report. Runs are made
one after another (each uses all cores), as run folders under --out, with
resume=true: a run that was cut off continues, a finished one is skipped.
At the end a table per run: N to 90 %, final success, env steps, wall time,
env steps per second while sampling and gradient steps per second.

    python bench/ddpg_door.py                                   # the full benchmark, seeds 0 1 2
    python bench/ddpg_door.py --seeds 0 --iterations 1 --trajectories-per-iter 4 -- \\
        algo.update_to_data=0.05 eval.episodes=4                # a smoke run
Arguments after -- are passed to every run as Hydra overrides.
"""

import argparse
import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMOS = REPO.parent / "shared/demos/hand_dapg/door-v0_demos.pickle"
RUNS = (("ddpg", "shaped"), ("ddpgfd", "sparse"))


def run_dir(out: Path, algo: str, reward: str, seed: int) -> Path:
    return out / f"door-{algo}-{reward}" / f"seed{seed}"


def train(args, algo: str, reward: str, seed: int, extra: list[str]) -> None:
    demos = ["demos=human", f"demos.path={args.demos}"] if algo == "ddpgfd" else ["demos=none"]
    command = [sys.executable, "-m", "dexrl.cli.train", "task=door", f"algo={algo}", f"reward={reward}",
               f"seed={seed}", f"iterations={args.iterations}", f"trajectories_per_iter={args.trajectories_per_iter}",
               *demos, "resume=true", f"hydra.run.dir={run_dir(args.out, algo, reward, seed)}", *extra]
    print(" ".join(command[1:]), flush=True)
    subprocess.run(command, cwd=REPO, check=True)


def mean_scalar(run: Path, name: str) -> float:
    """The mean over iterations of a logged scalar (NaN if it was never logged)."""
    path = run / "metrics" / "scalars" / f"{name}.csv"
    if not path.is_file():
        return float("nan")
    with open(path, newline="") as f:
        values = [float(row[1]) for row in csv.reader(f) if row]
    return statistics.mean(values) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--iterations", type=int, default=50, help="N: the budget is that of N DAPG iterations")
    parser.add_argument("--trajectories-per-iter", type=int, default=200, help="episodes per iteration (paper: 200)")
    parser.add_argument("--demos", default=str(DEMOS), help="DDPGfD's demonstrations (door human demos)")
    parser.add_argument("--out", type=Path, default=REPO / "outputs" / "bench" / "ddpg_door")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run (after --)")
    args = parser.parse_args()
    for seed in args.seeds:
        for algo, reward in RUNS:
            train(args, algo, reward, seed, args.overrides)
    print("\n| algo | reward | seed | N to 90 % | final success | env steps | wall time (s) | env steps/s sampling "
          "| env steps/s overall | gradient steps/s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for algo, reward in RUNS:
        for seed in args.seeds:
            run = run_dir(args.out, algo, reward, seed)
            s = json.loads((run / "summary.json").read_text())
            n = s["iterations_to_90"] if s["iterations_to_90"] is not None else "∞"
            print(f"| {algo} | {reward} | {seed} | {n} | {s['final_success_rate']:.2f} | {s['env_steps']} "
                  f"| {s['wall_time_s']:.0f} | {mean_scalar(run, 'time/steps_per_s'):.0f} "
                  f"| {s['env_steps'] / s['wall_time_s']:.0f} "
                  f"| {mean_scalar(run, 'time/ddpg_gradient_steps_per_s'):.0f} |")


if __name__ == "__main__":
    main()
