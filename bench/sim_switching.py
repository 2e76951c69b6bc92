"""What closed-loop stepping costs MuJoCo itself: Batch.step(nstep=5) per env step against one rollout.

An env must hand observations to its policy every env step (5 mj_steps), so each
of MuJoCo's threads switches to another simulation every 5 mj_steps; the limit
of env_throughput.py, (a), replays the same actions open loop and runs each
simulation's 1000 mj_steps in one go. This script measures that difference
alone, with no Python between calls but a control write: on one ``Batch``
(dexrl's per-simulation door models and initial states, the policy's recorded
actions), a Python loop of ``step(nstep=5)`` against ``rollout(1000 substeps)``,
which compute the same states bit for bit. It does so for the recorded
simulations ("distinct") and for num_envs copies of the first one ("copies"):
if the loop's extra time comes from switching between different simulations
(caches, branch predictors warmed on one simulation's contacts), it vanishes
for copies. Interleaved rounds, medians of per-round ratios.

    .venv/bin/python bench/sim_switching.py --num-envs 1 4 64 128 --threads 1 2 --out docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from mujoco.batch import Batch

from env_throughput import FRAME_SKIP, HORIZON, Replay, machine, make_net, write_markdown

BEGIN, END = "<!-- sim_switching:begin -->", "<!-- sim_switching:end -->"


def workloads(replay: Replay, threads: int, copies: bool):
    """(loop, rollout) callables on a fresh Batch of the replay's simulations, or copies of its first."""
    pick = (lambda x: np.repeat(x[:1], len(x), 0)) if copies else (lambda x: x)  # noqa: E731
    rows, ctrl_env, ctrl = pick(replay.rows), pick(replay.ctrl_env), pick(replay.ctrl)
    batch = Batch(replay.env.batch.model, len(rows), nthread=threads)
    for field, values in replay.env._fields.items():
        batch.expand(field)[:] = pick(values)
    control = batch.bind("ctrl")
    out = {}

    def loop() -> np.ndarray:
        batch.state[:] = rows
        for t in range(HORIZON):
            control[:] = ctrl_env[:, t]
            batch.step(nstep=FRAME_SKIP)
        return batch.bind("qpos").copy()

    def rollout() -> np.ndarray:
        batch.state[:] = rows
        out.update(batch.rollout(HORIZON * FRAME_SKIP, control=ctrl, out=out or None))
        return out["qpos"][:, -1].copy()

    return loop, rollout


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 4, 64, 128])
    p.add_argument("--threads", type=int, nargs="+", default=[1, os.cpu_count() or 1])
    p.add_argument("--rounds", type=int, default=9)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", nargs="*", default=[], help=".md file(s): the section between markers is replaced")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    net = make_net(39, 28, args.seed)  # door: 39 observations, 28 actions
    cases = []
    for n in args.num_envs:
        replay = Replay("door", n, net, args.seed)
        for threads in args.threads:
            for copies in (False, True):
                loop, rollout = workloads(replay, threads, copies)
                err = float(np.abs(loop() - rollout()).max())
                cases.append({"n": n, "threads": threads, "sims": "copies" if copies else "distinct",
                              "loop": loop, "rollout": rollout, "err": err, "rates": {"loop": [], "rollout": []}})
    for r in range(args.rounds):
        for case in cases if r % 2 == 0 else cases[::-1]:
            for kind in ("loop", "rollout") if r % 2 == 0 else ("rollout", "loop"):
                t0 = time.perf_counter()
                case[kind]()
                case["rates"][kind].append(case["n"] * HORIZON / (time.perf_counter() - t0))
        print(f"round {r + 1}/{args.rounds}", flush=True)
    lines = ["| num_envs | threads | simulations | rollout (env steps/s) | step(5) loop (env steps/s) "
             "| loop / rollout (median of rounds) | rounds | max state difference |",
             "|---:|---:|---|---:|---:|---:|---|---:|"]
    for c in cases:
        ratio = [a / b for a, b in zip(c["rates"]["loop"], c["rates"]["rollout"])]
        lines.append(f"| {c['n']} | {c['threads']} | {c['sims']} | {statistics.median(c['rates']['rollout']):,.0f} "
                     f"| {statistics.median(c['rates']['loop']):,.0f} | **{statistics.median(ratio):.3f}** "
                     f"| {', '.join(f'{x:.2f}' for x in ratio)} | {c['err']:.0e} |")
    info = machine()
    command = " ".join([".venv/bin/python", "bench/sim_switching.py"] + (argv if argv is not None else sys.argv[1:]))
    section = "\n".join([
        "## Closed-loop stepping against one rollout (`bench/sim_switching.py`)", "",
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; mujoco {info['versions']['mujoco']}.",
        "", f"Command: `{command}`", "",
        f"door, {HORIZON} env steps per simulation; {args.rounds} interleaved rounds; the loop and the rollout "
        "compute the same states (last column: largest difference of the final qpos).", "",
        *lines,
    ])
    print(section)
    for out in map(Path, args.out):
        write_markdown(out, section, BEGIN, END)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
