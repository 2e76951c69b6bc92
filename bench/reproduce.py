"""The paper's training experiments, one command each: runs for several seeds, then their table.

Each experiment is a set of `dexrl` runs (task x algo x reward x demos) for
--seeds, made one after another as run folders under --out in the CLI's own
layout (<task>-<algo>-<reward>[-<demos>demos]/seed<k>), always with
resume=true: a run that was cut off continues, a finished one is skipped, so
running the command again completes an experiment. At the end, one line per
run: N to 90 % (sampled trajectories and mean policy), final mean-policy
success, env steps, wall time, env steps per second while sampling and
overall, and gradient steps per second for the off-policy methods.

    python bench/reproduce.py door-dapg-shaped                 # seeds 0 1 2, 50 iterations
    python bench/reproduce.py door-ddpg --out outputs/bench/ddpg_door -- algo.update_to_data=0.01 threads=1
        (docs/results.md's DDPG runs also had algo.l2_biases=true: they were made before it was false)
    python bench/reproduce.py door-dapg-sparse --seeds 0 --iterations 2 -- trajectories_per_iter=4 num_envs=4
    python bench/reproduce.py hammer-dapg-sparse              # makes the expert demos first, if missing

Hammer, pen and relocate have no human demonstrations on this machine: their
experiments first make 25 from the released expert policy (--experts) with
`dexrl-demos generate`'s defaults, the paper's noise in actuator units, into
<--out>/demos/<task>-expert-v0.hdf5, unless that file exists, and train on
them.

Arguments after -- are passed to every run as Hydra overrides. `dexrl-report
--out DIR <the --out folder>` draws the curves and Table I from the same folders.
"""

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from released_data import POLICIES

from dexrl.config import run_name
from dexrl.demos import expert_demos_file
from dexrl.report.scalars import read_scalars
from dexrl.run_folder import SUMMARY_FILE

REPO = Path(__file__).resolve().parents[1]
EXPERTS = POLICIES

# experiment -> (task, [(algo, reward, demos)], iterations[, overrides]); demos: a conf/demos option
EXPERIMENTS = {
    # the main job: the released code's DAPG with a narrower clone and a larger step, shaped reward; paper: N = 42
    "door-dapg-shaped": ("door", [("dapg_tuned", "shaped", "human")], 50),
    # the released code's DAPG (with dapg_released's step) and the shaped reward, what the released code ran
    "door-dapg-shaped-released": ("door", [("dapg_released", "shaped", "human")], 50),
    # the paper's DAPG with the sparse reward (its Table I setting); paper: N = 42
    "door-dapg-sparse": ("door", [("dapg", "sparse", "human")], 50),
    # the released code's DAPG with the sparse reward: its constant demo weight keeps cloning until the
    # sampled episodes first open the door, then RL takes over (docs/results.md)
    "door-dapg-sparse-released": ("door", [("dapg_released", "sparse", "human")], 150),
    # DDPG (shaped) and DDPGfD (sparse, human demos) for the budget of 50 DAPG iterations
    "door-ddpg": ("door", [("ddpg", "shaped", "none"), ("ddpgfd", "sparse", "human")], 50),
    # NPG from scratch, shaped reward; paper: N = 146
    "door-npg": ("door", [("npg", "shaped", "none")], 200),
    # the paper's DAPG with the sparse reward on expert-made demos; paper (its human demos): N = 55, 30, 52
    "hammer-dapg-sparse": ("hammer", [("dapg", "sparse", "expert")], 60),
    "pen-dapg-sparse": ("pen", [("dapg", "sparse", "expert")], 80),
    # relocate's 5-epoch clone never succeeds on its own episodes, so the sparse reward gives RL no signal:
    # 30 epochs of BC (docs/results.md)
    "relocate-dapg-sparse": ("relocate", [("dapg", "sparse", "expert")], 60, ["algo.bc_epochs=30"]),
}


def run_dir(out: Path, task: str, algo: str, reward: str, demos: str, seed: int) -> Path:
    return out / run_name(task, algo, reward, demos) / f"seed{seed}"


def run(command: list[str]) -> None:
    print(" ".join(command[1:]), flush=True)
    subprocess.run([sys.executable, *command], cwd=REPO, check=True)


def expert_demos(task: str, out: Path, experts: Path, episodes: int) -> Path:
    """<out>/demos/<task>-expert-v0.hdf5, made from the released expert first if it is not there."""
    path = out / "demos" / expert_demos_file(task)
    if not path.is_file():
        policy = experts / f"{task}-v0.pickle"
        if not policy.is_file():
            sys.exit(f"reproduce: error: the released {task} expert {policy} is missing, so its demos "
                     f"cannot be made: set DEXRL_SHARED or --experts, or put demos at {path}")
        run(["-m", "dexrl.cli.demos", "generate", f"task={task}", f"policy={policy}", f"episodes={episodes}",
             "noise=0.1", "max_attempts=500", f"out={path}", f"hydra.run.dir={path.parent / (task + '-generate')}"])
    return path


def train(task: str, algo: str, reward: str, demos: str, seed: int, iterations: int, out: Path,
          extra: list[str]) -> None:
    run(["-m", "dexrl.cli.train", f"task={task}", f"algo={algo}", f"reward={reward}", f"demos={demos}",
         f"seed={seed}", f"iterations={iterations}", "resume=true",
         f"hydra.run.dir={run_dir(out, task, algo, reward, demos, seed)}", *extra])


def mean_scalar(run: Path, name: str) -> float:
    """The mean over iterations of a logged scalar (NaN if it was never logged)."""
    values, _ = read_scalars(run / "metrics" / "scalars" / f"{name}.csv")
    return statistics.mean(values.values()) if values else float("nan")


def table_line(run: Path, algo: str, reward: str, demos: str, seed: int) -> str:
    s = json.loads((run / SUMMARY_FILE).read_text())
    n = lambda key: "∞" if s[key] is None else str(s[key])  # noqa: E731
    grad = mean_scalar(run, "time/ddpg_gradient_steps_per_s")
    return (f"| {algo} | {reward} | {demos} | {seed} | {n('iterations_to_90')} | {n('iterations_to_90_eval')} "
            f"| {s['final_success_rate']:.2f} | {s['env_steps']:,} | {s['wall_time_s']:.0f} "
            f"| {mean_scalar(run, 'time/steps_per_s'):.0f} | {s['env_steps'] / s['wall_time_s']:.0f} "
            f"| {'–' if grad != grad else f'{grad:.0f}'} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("experiment", choices=sorted(EXPERIMENTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--iterations", type=int, help="RL iterations per run (default: the experiment's)")
    parser.add_argument("--out", type=Path, default=REPO / "outputs" / "runs")
    parser.add_argument("--experts", type=Path, default=EXPERTS, help="the released mjrl policies (expert demos)")
    parser.add_argument("--demo-episodes", type=int, default=25, help="expert demos to make")
    argv = sys.argv[1:] if argv is None else argv
    cut = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:cut])
    args.out = args.out.resolve()  # from the caller's folder, though the runs train in the repo's
    args.overrides = argv[cut + 1:]  # Hydra overrides for every run
    task, runs, iterations, *overrides = EXPERIMENTS[args.experiment]
    iterations = args.iterations or iterations
    overrides = [*(overrides[0] if overrides else []), *args.overrides]  # the command line's last: they win
    if any(demos == "expert" for _, _, demos in runs):
        path = expert_demos(task, args.out, args.experts.resolve(), args.demo_episodes)
        overrides.insert(0, f"demos.path={path}")
    for seed in args.seeds:
        for algo, reward, demos in runs:
            train(task, algo, reward, demos, seed, iterations, args.out, overrides)
    print(f"\n{args.experiment}: {task}, {iterations} iterations")
    print("| algo | reward | demos | seed | N to 90 % | N (mean policy) | final success | env steps | wall time (s) "
          "| env steps/s sampling | env steps/s overall | gradient steps/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for algo, reward, demos in runs:
        for seed in args.seeds:
            print(table_line(run_dir(args.out, task, algo, reward, demos, seed), algo, reward, demos, seed))


if __name__ == "__main__":
    main()
