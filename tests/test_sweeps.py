"""Sweeps: the shipped launchers run jobs with their share of the cores, a failed job loses no other
job's results, and a sweep run again skips the runs that finished."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from commands import REPO, train_cli
from composing import composed, hydra_config

from dexrl.cli._hydra import threads_per_job
import dexrl.experiment.experiment as experiment_module
from dexrl.experiment import Experiment, RunRefused

BUDGET = ["iterations=1", "trajectories_per_iter=2", "num_envs=2", "eval.episodes=2", "eval.every=1", "wandb=false",
          "progress=false"]
TINY = ["task=door", "algo=npg", *BUDGET]


def sweep(*args, sweep_dir):
    return train_cli("-m", *args, f"hydra.sweep.dir={sweep_dir}")


def test_threads_per_job_shares_the_cores(monkeypatch):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: set(range(8)))
    assert [threads_per_job(n) for n in (1, 2, 3, -1, -2, 16)] == [8, 4, 2, 1, 1, 1]


@pytest.mark.parametrize("launcher,target,threads", [
    ("parallel", "hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "1"),  # n_jobs -1: a job per core
    ("slurm", "hydra_submitit_launcher.submitit_launcher.SlurmLauncher", "4"),
    ("local", "hydra_submitit_launcher.submitit_launcher.LocalLauncher", "1"),
])
def test_launcher_configs_compose(launcher, target, threads):
    cfg = hydra_config(f"hydra/launcher={launcher}", hydra=True)
    assert cfg.hydra.launcher._target_ == f"hydra_plugins.{target}"
    assert cfg.hydra.job.env_set.DEXRL_THREADS == threads
    if launcher == "slurm":
        assert cfg.hydra.launcher.timeout_min == 720 and cfg.hydra.launcher.max_num_timeout == 3


def test_the_parallel_launcher_gives_each_job_its_share_of_the_cores(monkeypatch):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: set(range(8)))
    shares = {n: hydra_config("hydra/launcher=parallel", f"hydra.launcher.n_jobs={n}", hydra=True).hydra.job.env_set
              for n in (2, 3, -1)}
    assert {n: env.DEXRL_THREADS for n, env in shares.items()} == {2: "4", 3: "2", -1: "1"}


def test_threads_come_from_the_launchers_variable(monkeypatch):
    monkeypatch.delenv("DEXRL_THREADS", raising=False)  # as outside a sweep job
    assert composed().threads == 0
    monkeypatch.setenv("DEXRL_THREADS", "3")
    assert composed().threads == 3


def test_resume_skips_a_finished_run_and_extends_a_shorter_one(tmp_path, monkeypatch):
    run = tmp_path / "run"
    fresh = Experiment(composed(*TINY, "threads=1"), run)
    assert (run / "config.json").is_file()  # set up, not yet run: dexrl-report shows it in progress
    first = fresh.run()
    saved = (run / "summary.json").read_text()
    metrics = (run / "metrics" / "scalars" / "env_steps.csv").read_text()

    def no_work(*args, **kwargs):
        raise AssertionError("an env was built: work was done")

    monkeypatch.setattr(experiment_module, "make_env", no_work)  # a finished run returns its summary, no env built
    again = Experiment(composed(*TINY, "threads=2", "resume=true"), run)
    assert again.run() == first
    assert (run / "summary.json").read_text() == saved
    assert (run / "metrics" / "scalars" / "env_steps.csv").read_text() == metrics
    assert json.loads((run / "config.json").read_text())["threads"] == 1  # its record untouched
    monkeypatch.undo()
    longer = Experiment(composed(*TINY, "iterations=2", "resume=true"), run).run()
    assert longer["iterations"] == 2 and longer["env_steps"] == 2 * 2 * 200
    monkeypatch.setattr(experiment_module, "make_env", no_work)  # refused before any env is built
    with pytest.raises(RunRefused, match="config differs from the saved one in: seed"):
        Experiment(composed(*TINY, "iterations=3", "resume=true", "seed=1"), run)
    with pytest.raises(ValueError, match="resume=true with iterations=1, but the run in .* is at iteration 2 "
                                         "already: ask for iterations >= 2"):
        Experiment(composed(*TINY, "iterations=1", "resume=true"), run)


@pytest.mark.parametrize("overrides,folder", [
    (["task=pen", "algo=dapg", "reward=sparse", "seed=2"], "pen-dapg-sparse/seed2"),
    (["task=pen", "algo=dapg", "reward=sparse", "demos=expert"], "pen-dapg-sparse-expertdemos/seed0"),
    (["algo=npg", "demos=none"], "door-npg-shaped/seed0"),
    (["algo=npg", "demos=expert"], "door-npg-shaped/seed0"),  # NPG reads no demos: one folder either way
    (["algo=ddpg", "demos=expert"], "door-ddpg-shaped/seed0"),
    (["algo=ddpgfd", "demos=expert"], "door-ddpgfd-shaped-expertdemos/seed0"),
])
def test_run_folders_keep_runs_on_different_demos_apart(overrides, folder):
    cfg = hydra_config(*overrides, hydra=True)
    assert cfg.hydra.run.dir == f"outputs/runs/{folder}"
    assert cfg.hydra.sweep.subdir == folder


def test_joblib_sweep_keeps_the_others_results_when_a_job_fails_and_a_rerun_skips_them(tmp_path):
    """Two NPG jobs train side by side while a DAPG job fails at start (no demo file); the same
    command run again (no resume=true) skips both finished runs and fails the DAPG job again."""
    args = ["task=door", "algo=npg,dapg", "seed=0,1", "demos.path=/nowhere/demos.pickle", *BUDGET]
    p = sweep("hydra/launcher=parallel", *args, sweep_dir=tmp_path)
    assert p.returncode != 0
    assert "dexrl: error in" in p.stderr and "demo file /nowhere/demos.pickle does not exist" in p.stderr
    done = [tmp_path / "door-npg-shaped" / f"seed{k}" for k in (0, 1)]
    summaries = [json.loads((d / "summary.json").read_text()) for d in done]
    assert [(s["iterations"], s["env_steps"]) for s in summaries] == [(1, 2 * 200)] * 2
    assert all(json.loads((d / "config.json").read_text())["threads"] == 1 for d in done)  # a job per core
    for k in (0, 1):
        failed = tmp_path / "door-dapg-shaped" / f"seed{k}"
        assert (failed / "error.txt").read_text().startswith("demo file /nowhere/demos.pickle does not exist; make some")
        assert not (failed / "summary.json").exists()

    saved = [(d / "summary.json").read_text() for d in done]
    again = sweep(*args, sweep_dir=tmp_path)
    assert again.returncode != 0 and (tmp_path / "door-dapg-shaped" / "seed0" / "error.txt").is_file()
    assert [(d / "summary.json").read_text() for d in done] == saved
    for s in summaries:  # the saved summaries, not reruns
        assert f"env_steps=400 wall_time_s={s['wall_time_s']}" in again.stdout
    refused = sweep("task=door", "algo=npg", "seed=0", "resume=false", *BUDGET, sweep_dir=tmp_path)
    assert refused.returncode != 0 and "already holds checkpoints: pass resume=true" in refused.stderr
    assert [(d / "summary.json").read_text() for d in done] == saved  # the refused job's run as it was
    assert not (done[0] / "error.txt").exists()  # the finished run in that folder is not marked failed
    (done[0] / "error.txt").write_text("an earlier failure of this run\n")
    again_refused = sweep("task=door", "algo=npg", "seed=0", "resume=false", *BUDGET, sweep_dir=tmp_path)
    assert again_refused.returncode != 0
    assert (done[0] / "error.txt").read_text() == "an earlier failure of this run\n"  # the run's own, kept


def test_error_txt_marks_a_failed_job_and_no_other_run(tmp_path):
    """A sweep job's error.txt marks its folder failed (the report skips it). A job refused before its run
    claims a folder that holds a run (a typo in a sweep run again) leaves that run unmarked; a run that claims
    the folder, in a sweep or alone, clears the mark of an earlier failure there."""
    done = tmp_path / "door-npg-shaped" / "seed0"
    shared = sweep(*TINY, "algo.step_size=0.05,-1", sweep_dir=tmp_path)  # one folder, one process: the second job
    assert shared.returncode != 0 and "algo.step_size must be > 0" in shared.stderr  # is refused after the first
    assert (done / "summary.json").is_file() and not (done / "error.txt").exists()  # trained there: not its error
    typo = sweep(*TINY, "seed=0,1", "iterations=-1", sweep_dir=tmp_path)
    assert typo.returncode != 0 and "iterations must be >= 0, got -1" in typo.stderr
    assert not (done / "error.txt").exists()  # the finished run is not this error's
    assert (tmp_path / "door-npg-shaped" / "seed1" / "error.txt").read_text().startswith("iterations must be >= 0")
    (done / "error.txt").write_text("an earlier failure\n")
    alone = train_cli(*TINY, "iterations=-1", f"hydra.run.dir={done}")
    assert alone.returncode == 2 and (done / "error.txt").read_text() == "an earlier failure\n"
    resumed = train_cli(*TINY, "iterations=2", "resume=true", f"hydra.run.dir={done}")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((done / "summary.json").read_text())["iterations"] == 2 and not (done / "error.txt").exists()


def test_a_single_run_does_not_resume_by_default():
    assert composed().resume is False


def test_submitit_local_launcher_runs_a_job(tmp_path):
    p = sweep("hydra/launcher=local", *TINY, sweep_dir=tmp_path)
    assert p.returncode == 0, p.stderr
    run = tmp_path / "door-npg-shaped" / "seed0"
    assert json.loads((run / "summary.json").read_text())["env_steps"] == 2 * 200
    assert json.loads((run / "config.json").read_text())["threads"] == 1
    assert list((tmp_path / ".submitit").glob("*/*_log.out"))


def test_a_submitit_job_warned_of_preemption_checkpoints_its_iteration_and_is_requeued(tmp_path):
    """SIGUSR2, SLURM's warning through submitit, to the job's process mid-run: dexrl checkpoints the iteration
    in progress (none was due), submitit requeues the job, and the requeued job continues from there."""
    args = ["task=door", "algo=npg", "iterations=5", "checkpoint_every=100", *BUDGET[1:]]
    sweeping = subprocess.Popen([sys.executable, "-m", "dexrl.cli.train", "-m", "hydra/launcher=local", *args,
                                 f"hydra.sweep.dir={tmp_path}"], cwd=REPO, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
    run = tmp_path / "door-npg-shaped" / "seed0"
    deadline = time.time() + 300
    while not (run / "checkpoints" / "iter_000000.pt").exists() and time.time() < deadline:
        time.sleep(0.05)
    assert (run / "checkpoints" / "iter_000000.pt").exists(), "the job wrote no checkpoint in 300 s"
    job = subprocess.run(["pgrep", "-f", f"submitit.core._submit {tmp_path}"], capture_output=True, text=True)
    assert job.stdout.split(), "the job's process ended before it could be warned"
    os.kill(int(job.stdout.split()[0]), signal.SIGUSR2)
    stderr = sweeping.communicate(timeout=300)[1]
    assert sweeping.returncode == 0, stderr
    log = (run / "train.log").read_text()
    resumed = re.search(r"resuming from \S+iter_(\d+)\.pt: iteration (\d+) done", log)
    assert "Requeued job" in log and resumed and 1 <= int(resumed[1]) == int(resumed[2]) < 5
    assert json.loads((run / "summary.json").read_text())["iterations"] == 5
    rows = (run / "metrics" / "scalars" / "train" / "success_rate.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, 6))  # each iteration logged once
