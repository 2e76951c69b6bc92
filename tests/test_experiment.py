"""The training run end to end: configs compose, algorithms run, runs resume exactly."""

import errno
import fcntl
import io
import json
import logging
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import pytest
import torch
from commands import REPO, train_cli
from composing import composed
from hydra import compose, initialize_config_dir
from shared_data import DOOR_DEMOS, expert, needs_shared
from terminal import as_from_a_terminal

from dexrl._atomic import write_atomically, write_text_atomically
from dexrl.algorithms import AGENTS
from dexrl.cli._hydra import CONF_DIR, register_configs, typed_config
from dexrl.collectors.episodes import EpisodeStats
from dexrl.config import ALGO_CONFIGS, recorded_demos_name
from dexrl.demos import demos_fingerprint, load_demos
from dexrl.experiment import Experiment, ExperimentConfig
from dexrl.experiment.checkpoint import load_checkpoint
from dexrl.experiment.experiment import RunRefused, claim_run_folder, first_iteration_reaching, validate
from dexrl.policies import load_policy
from dexrl.policies.mjrl import load_mjrl_policy
from dexrl.run_folder import latest_checkpoint

TINY = ["trajectories_per_iter=4", "num_envs=4", "eval.episodes=2", "eval.every=1", "wandb=false",
        "progress=false", "threads=1", f"demos.path={DOOR_DEMOS}", "algo.bc_epochs=1"]


@pytest.mark.parametrize("task", ["relocate", "pen", "door", "hammer"])
@pytest.mark.parametrize("algo", sorted(p.stem for p in (CONF_DIR / "algo").glob("*.yaml")))
@pytest.mark.parametrize("reward", ["shaped", "sparse"])
def test_every_config_composes_into_typed_objects(task, algo, reward):
    cfg = composed(f"task={task}", f"algo={algo}", f"reward={reward}")
    validate(cfg)
    assert cfg.task.name == task and cfg.algo.name == algo and cfg.reward.type == reward
    assert type(cfg.algo) in AGENTS  # a typed config that names its algorithm


def test_the_reports_algorithm_families_are_the_agents():
    """config.ALGO_CONFIGS (what the report reads saved configs as) lists the families AGENTS trains."""
    assert set(ALGO_CONFIGS) == set(AGENTS)


@pytest.mark.parametrize("algo", ["dapg", "ddpgfd"])
def test_an_algorithm_that_learns_from_demos_is_refused_without_them(tmp_path, algo):
    with pytest.raises(ValueError, match=re.escape(f"algo {algo} needs demonstrations: set demos (e.g. demos=human) "
                                                   "or demos.path")):
        Experiment(composed(f"algo={algo}", "demos=none", *TINY[:-2]), tmp_path / "run")  # before any file
    assert not (tmp_path / "run").exists()


def test_the_demos_groups_default_paths(monkeypatch):
    monkeypatch.delenv("DEXRL_DATA_DIR", raising=False)
    assert composed().demos.path == "../shared/demos/hand_dapg/door-v0_demos.pickle"
    assert composed("task=pen", "demos=expert").demos.path == "data/pen-expert-v0.hdf5"
    assert composed("demos=minari").demos.path == "D4RL/door/human-v2"
    monkeypatch.setenv("DEXRL_DATA_DIR", "/d")
    assert composed("task=pen", "demos=expert").demos.path == "/d/pen-expert-v0.hdf5"


def test_defaults():
    """The main job is DAPG-tuned on door with the shaped reward; algo=dapg is the paper's."""
    cfg = composed()
    assert (cfg.task.name, cfg.algo.name, cfg.reward.type) == ("door", "dapg_tuned", "shaped")
    assert cfg.trajectories_per_iter == 200 and cfg.eval.episodes == 100
    tuned = cfg.algo
    assert (tuned.weighting, tuned.lam0, tuned.bc_loss, tuned.bc_epochs, tuned.step_size) == ("constant", 0.01, "nll",
                                                                                             30, 0.5)
    released = composed("algo=dapg_released").algo
    assert (released.weighting, released.lam0, released.bc_loss, released.step_size) == ("constant", 0.01, "mse", 0.2)
    a = composed("algo=dapg").algo
    assert (a.lam0, a.lam1, a.weighting, a.step_size, a.gamma, a.gae_lambda) == (0.1, 0.95, "paper", 0.05, 0.995, 0.97)
    assert a.hidden_sizes == [32, 32] and a.min_log_std == -3.0 and a.bc_loss == "nll"


def test_bad_config_is_refused_at_start(tmp_path):
    out = f"hydra.run.dir={tmp_path}/run"
    typo = train_cli("algo.stepsize=0.1", out)
    assert typo.returncode != 0 and "Key 'stepsize' not in 'PolicyGradientConfig'" in typo.stderr  # Hydra's
    wrong_type = train_cli("algo.step_size=big", out)
    assert wrong_type.returncode != 0
    assert "Value 'big' of type 'str' could not be converted to Float" in wrong_type.stderr
    negative = train_cli("algo.step_size=-1", out)
    assert negative.returncode == 2
    assert "dexrl: error: algo.step_size must be > 0 and finite, got -1.0" in negative.stderr
    task = train_cli("task=drawer", out)
    assert task.returncode != 0 and "Could not find 'task/drawer'" in task.stderr  # Hydra's, with the valid ones
    schema = train_cli("algo=ddpg_schema", out)  # the schemas are not in the algo group: Hydra lists the algorithms
    assert schema.returncode != 0 and "Could not find 'algo/ddpg_schema'" in schema.stderr
    assert "\tbc\n\tbc_rl\n\tdapg\n\tdapg_released\n\tdapg_tuned\n\tddpg\n\tddpgfd\n\tnpg\n" in schema.stderr
    missing = train_cli("demos.path=/nowhere/demos.pickle", out)
    assert missing.returncode == 2 and "demo file /nowhere/demos.pickle does not exist" in missing.stderr
    assert not (tmp_path / "run" / "checkpoints").exists()
    debug = train_cli("algo.step_size=-1", out, env={**os.environ, "DEXRL_DEBUG": "1"})
    assert debug.returncode != 0 and "Traceback" in debug.stderr and "ValueError: algo.step_size" in debug.stderr


@pytest.mark.parametrize("config_name, overrides, message", [
    ("config", ["+algo.stepsize=0.1", "+iteration=3"], "unknown keys algo.stepsize (did you mean algo.step_size?), "
                                                       "iteration (did you mean iterations?): not a setting of this "
                                                       "command (+key=value adds a key to the config, but nothing "
                                                       "reads it)"),
    ("eval", ["policy=x", "+episode=5"], "unknown key episode (did you mean episodes?)"),
    ("demos_generate", ["policy=x", "+task.mass=2"], "unknown key task.mass (did you mean task.mass_scale?)"),
    ("config", ["+eval.episode=5"], "unknown key eval.episode (did you mean eval.episodes?)"),  # not the section
    ("eval", ["policy=x", "+grid.foo=2"], "unknown key grid.foo: not a setting"),  # nothing close: no section named
    # OmegaConf lets a list in as an element of a list[float]
    ("eval", ["policy=x", "grid.mass=[[1,2]]"], "grid.mass must be a list of numbers, got [[1, 2]]"),
    ("eval", ["policy=x", "grid.size=[1,[2]]"], "grid.size must be a list of numbers, got [1.0, [2]]"),
    ("config", ["algo=ddpg", "algo.hidden_sizes=[[400],300]"], "algo.hidden_sizes must be a list of numbers, got "
                                                               "[[400], 300]"),
])
def test_keys_added_with_plus_and_lists_inside_lists_of_numbers_are_refused(config_name, overrides, message):
    """+key=value is Hydra's advice for a key it does not know (algo.stepsize): the key would be dropped unread.
    And a list within a list of numbers, which Hydra lets through."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name=config_name, overrides=overrides)
    with pytest.raises(ValueError, match=re.escape(message)):
        typed_config(cfg)


@pytest.mark.parametrize("override, message", [
    ("algo.bc_candidates=0", "algo.bc_candidates must be >= 1, and 1 unless algo.bc_epochs > 0 (it picks among "
                             "clones), got 0"),
    ("algo=npg algo.bc_candidates=2", "algo.bc_candidates must be >= 1, and 1 unless algo.bc_epochs > 0"),
    ("algo.value_batch_size=0", "algo.bc_batch_size/value_batch_size/value_epochs must be >= 1 each, got (32, 0, 2)"),
    ("algo.step_size=inf", "algo.step_size must be > 0 and finite, got inf"),
    ("algo.cg_init=ones", "algo.cg_init must be zero or gradient, got 'ones'"),
    ("algo.cg_stop=never", "algo.cg_stop must be relative or absolute, got 'never'"),
    ("algo.flat_advantages=keep", "algo.flat_advantages must be zero or whiten, got 'keep'"),
    ("algo.cg_iters=0", "algo.cg_iters/damping must be cg_iters >= 1, damping >= 0, got (0, 0.0001)"),
    ("algo.hidden_sizes=[]", "algo.hidden_sizes must be a non-empty list of sizes >= 1, got []"),
    ("algo.value_lr=0", "algo.bc_lr/value_lr/value_weight_decay must be learning rates > 0"),
    ("torch_threads=0", "torch_threads must be >= 1, got 0"),
    ("threads=-1", "threads must be >= 0 (0: all cores), got -1"),
    ("seed=-1", "seed must be an integer in [0, 2**32), got -1"),
    ("seed=99999999999999999999", "seed must be an integer in [0, 2**32), got 99999999999999999999"),
    ("task.size_scale=1.2", "task.size_scale must be 1 for door, got 1.2: the door panel hangs on a hinge"),
    ("task=relocate task.mass_scale=[2,1]", "task.mass_scale must be positive with low <= high, got [2, 1]"),
    ("algo=npg algo.rl=false", "algo.rl/bc_epochs must be rl=true or bc_epochs > 0 (else nothing is trained), "
                               "got (False, 0)"),
    ("algo=ddpg algo.rl=false", "algo.rl/update_to_data/pretrain_steps must be rl=true with update_to_data > 0, "
                                "or pretrain_steps > 0 (else nothing is trained), got (False, 1.0, 0)"),
    ("algo=ddpg algo.update_to_data=0", "algo.rl/update_to_data/pretrain_steps must be rl=true with "
                                        "update_to_data > 0, or pretrain_steps > 0 (else nothing is trained), "
                                        "got (True, 0.0, 0)"),
    ("algo=npg algo.init_log_std=-5", "algo.init_log_std must be >= algo.min_log_std (the floor of the policy's "
                                      "log std, else its first episodes are sampled below it), got (-5.0, -3.0)"),
    ("checkpoint_every=0", "checkpoint_every must be >= 1, got 0"),
    ("eval.episodes=0", "eval.episodes must be >= 1, got 0"),
    ("eval.every=-1", "eval.every must be >= 0, got -1"),
    ("trajectories_per_iter=0", "trajectories_per_iter must be >= 1, got 0"),
    ("iterations=-1", "iterations must be >= 0, got -1"),
    ("num_envs=-1", "num_envs must be >= 0 (0: trajectories_per_iter) and at most trajectories_per_iter (more "
                    "would simulate episodes that are thrown away), got -1"),
    ("num_envs=201", "num_envs must be >= 0 (0: trajectories_per_iter) and at most trajectories_per_iter"),
    ("reward.type=dense", "reward.type must be shaped or sparse, got 'dense'"),
    # inf passes "> 0", and then every update is non-finite: each float setting must be finite
    ("algo.bc_lr=inf", "algo.bc_lr must be a finite number, got inf"),
    ("algo.init_log_std=inf", "algo.init_log_std must be a finite number, got inf"),
    ("algo.damping=inf", "algo.damping must be a finite number, got inf"),
    ("algo=ddpg algo.update_to_data=inf", "algo.update_to_data must be a finite number, got inf"),
    ("algo=ddpg algo.noise_sigma=inf", "algo.noise_sigma must be a finite number, got inf"),
    # sizes beyond memory: refused before the env is built, not when the first transitions are stored
    ("algo=ddpg algo.buffer_size=100000000000", "algo.buffer_size must be small enough for this machine's"),
    ("algo.hidden_sizes=[1000000000]", "algo.hidden_sizes must be small enough for this machine's"),
])
def test_bad_algorithm_and_thread_values_are_refused_by_name(override, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        validate(composed(*override.split()))


@needs_shared
def test_demos_of_the_wrong_task_are_refused_before_training(tmp_path):
    with pytest.raises(ValueError, match="task hammer expects 46 and 26"):
        Experiment(composed("task=hammer", *TINY), tmp_path / "run")


def test_missing_demos_are_refused_with_where_else_to_get_them(tmp_path, monkeypatch):
    """The issue's `dexrl algo=dapg task=pen reward=sparse` on a machine without pen's human demos."""
    monkeypatch.delenv("DEXRL_DATA_DIR", raising=False)
    pickle = tmp_path / "pen-v0_demos.pickle"
    with pytest.raises(FileNotFoundError) as refused:
        Experiment(composed("algo=dapg", "task=pen", "reward=sparse", f"demos.path={pickle}"), tmp_path / "run")
    assert str(refused.value) == (
        f"demo file {pickle} does not exist; make some from an expert with `dexrl-demos generate task=pen "
        "policy=<expert> out=data/pen-expert-v0.hdf5`, then demos=expert; or read the human ones from Minari "
        "with demos=minari (D4RL/pen/human-v2)")
    assert not (tmp_path / "run" / "config.json").exists()  # a run refused at setup leaves no trace for the report
    monkeypatch.setenv("DEXRL_DATA_DIR", str(tmp_path / "data"))  # demos=expert reads there: the hint writes there
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError) as refused:
        Experiment(composed("algo=dapg", "task=pen", "demos.path=pen-v0_demos.pickle"), tmp_path / "run")
    assert str(refused.value).startswith(
        f"demo file pen-v0_demos.pickle does not exist (relative to the current folder, {tmp_path}); make some from "
        f"an expert with `dexrl-demos generate task=pen policy=<expert> out={tmp_path}/data/pen-expert-v0.hdf5`")
    assert not (tmp_path / "run" / "checkpoints").exists()


@needs_shared
def test_a_skipped_update_is_warned_about_in_the_runs_log(tmp_path):
    """BC with an absurd learning rate diverges; its skipped steps are written to train.log and the run ends."""
    run = tmp_path / "run"
    p = train_cli("iterations=1", *TINY, "algo.bc_lr=1e30", f"hydra.run.dir={run}")
    assert p.returncode == 0, p.stderr
    log = (run / "train.log").read_text()
    assert re.search(r"WARNING.*behaviour cloning skipped \d+ minibatch step\(s\) with a non-finite loss", log)
    assert json.loads((run / "summary.json").read_text())["iterations"] == 1


def test_a_warning_repeated_at_later_iterations_reaches_the_log_each_time(caplog):
    """Python shows a warning from one line once per process; a run logs each skipped value fit."""
    from dexrl.cli.train import log_warnings
    from dexrl.policies.value import ValueBaseline, ValueFitter

    log_warnings()
    fitter = ValueFitter(ValueBaseline(obs_dim=3, hidden_sizes=(4,)))
    obs, steps, targets = torch.zeros(8, 3), torch.zeros(8), torch.full((8,), float("nan"))
    with caplog.at_level(logging.WARNING, logger="py.warnings"):
        for _ in range(3):  # three iterations whose returns are not finite
            assert fitter.fit(obs, steps, targets)["value_skipped"] == 1.0
    skips = [r for r in caplog.records if "value fit skipped: its loss on this iteration" in r.getMessage()]
    assert len(skips) == 3


def test_the_summary_takes_n_from_sampled_episodes_and_the_final_success_from_the_last_evaluation(tmp_path):
    ex = Experiment(composed("task=pen", "algo=npg", "iterations=3", *TINY, "algo.bc_epochs=0"), tmp_path / "run")
    ex.iteration = 3
    ex.history = [{"iteration": 1, "train/success_rate": 0.5, "eval/success_rate": 0.0},
                  {"iteration": 2, "train/success_rate": 0.9, "eval/success_rate": 0.8},
                  {"iteration": 3, "train/success_rate": 0.7, "eval/success_rate": 0.95}]
    s = ex.finish()
    assert (s["iterations_to_90"], s["iterations_to_90_eval"], s["final_success_rate"]) == (2, 3, 0.95)
    assert (s["trajectories_per_iter"], s["horizon"]) == (4, 100)  # what the report's robot hours come from


def metrics(run: Path) -> dict:
    """Every logged scalar but the timings, byte for byte."""
    scalars = run / "metrics" / "scalars"
    return {p.relative_to(scalars).as_posix(): p.read_bytes() for p in sorted(scalars.rglob("*.csv"))
            if p.parent.name != "time"}


@needs_shared
@pytest.mark.parametrize("algo", ["npg", "bc", "dapg"])
def test_each_algorithm_runs_end_to_end(tmp_path, algo):
    run = tmp_path / algo
    from_scratch = ["algo.bc_epochs=0"] if algo == "npg" else []  # TINY's one BC epoch would make it BC + RL
    summary = Experiment(composed(f"algo={algo}", "iterations=2", *TINY, *from_scratch), run).run()
    assert (run / "metrics" / "scalars" / "bc").is_dir() == (algo != "npg")
    for key, metric in (("iterations_to_90", "train"), ("iterations_to_90_eval", "eval")):  # BC: no RL iterations
        file = run / "metrics/scalars" / metric / "success_rate.csv"
        logged = [line.split(",") for line in file.read_text().split()] if file.is_file() else []
        assert summary[key] == next((int(i) for i, v in logged if int(i) >= 1 and float(v) >= 0.9), None)
    last_eval = (run / "metrics" / "scalars" / "eval" / "success_rate.csv").read_text().split()[-1]
    assert summary["final_success_rate"] == pytest.approx(float(last_eval.split(",")[1]))
    assert summary["wall_time_s"] > 0
    assert json.loads((run / "summary.json").read_text()) == summary
    assert summary["env_steps"] == (2 * 4 * 200 if algo != "bc" else 0)
    assert summary["versions"]["mujoco"] == mujoco.__version__ and summary["versions"]["torch"] == torch.__version__
    assert set(summary["versions"]) == {"mujoco", "torch", "torchrl", "tensordict", "numpy"}
    # which demos it learnt from, by content: the same digest as the file's demos give, none without demos
    demos = load_demos(DOOR_DEMOS, "door")
    assert summary["demos_sha256"] == (None if algo == "npg" else demos_fingerprint(demos))
    assert (run / "policy.pt").is_file() and list((run / "checkpoints").glob("iter_*.pt"))
    final, latest = load_policy(run / "policy.pt"), load_policy(latest_checkpoint(run / "checkpoints"))
    assert all(torch.equal(a, b) for a, b in zip(final.state_dict().values(), latest.state_dict().values()))
    rows = (run / "metrics" / "scalars" / "eval" / "success_rate.csv").read_text().splitlines()
    assert len(rows) == (3 if algo != "bc" else 1)  # iteration 0 (after BC) and every iteration
    if algo != "bc":
        assert (run / "metrics" / "scalars" / "train" / "success_rate.csv").read_text().count("\n") == 2


@needs_shared
def test_a_policy_that_already_succeeds_reaches_90_percent_at_the_first_iteration(tmp_path):
    """N end to end with a number to find: NPG started from the released door expert succeeds on its first
    iteration's own episodes and on the evaluation after it, so both Ns are 1, from the logged rates."""
    run = tmp_path / "run"
    ex = Experiment(composed("algo=npg", "iterations=2", *TINY, "algo.bc_epochs=0"), run)
    ex.agent.policy.load_state_dict(load_mjrl_policy(expert("door")).state_dict())
    summary = ex.run()
    assert (summary["iterations_to_90"], summary["iterations_to_90_eval"]) == (1, 1)
    train = (run / "metrics" / "scalars" / "train" / "success_rate.csv").read_text().split()
    assert train[0] == "1,1.0"


@needs_shared
def test_a_run_from_plain_python_keeps_an_offline_wandb_run_across_a_resume(tmp_path):
    """No Hydra: the dataclasses alone make a run; its W&B run is offline, and a resume continues the same one."""
    from dexrl.config import DemosConfig, EvalSettings, PolicyGradientConfig, TaskConfig

    def cfg(iterations, resume=False):
        return ExperimentConfig(task=TaskConfig("door"), algo=PolicyGradientConfig(bc_epochs=1),
                                demos=DemosConfig(path=str(DOOR_DEMOS)), eval=EvalSettings(every=1, episodes=2),
                                iterations=iterations, trajectories_per_iter=4, num_envs=4, threads=1,
                                checkpoint_every=1, progress=False, wandb=True, resume=resume)

    run = tmp_path / "run"
    Experiment(cfg(1), run).run()
    (first,) = (run / "wandb").glob("offline-run-*")
    run_id = first.name.rsplit("-", 1)[1]
    assert (first / f"run-{run_id}.wandb").stat().st_size > 0
    summary = Experiment(cfg(2, resume=True), run).run()
    assert summary["iterations"] == 2
    runs = sorted((run / "wandb").glob("offline-run-*"))
    assert {r.name.rsplit("-", 1)[1] for r in runs} == {run_id}  # the same W&B run, for `wandb sync`
    assert all((r / f"run-{run_id}.wandb").stat().st_size > 0 for r in runs)


@needs_shared
def test_a_failed_run_lets_go_of_its_wandb_run_and_folder_for_the_next_in_the_process(tmp_path):
    """A sweep's jobs may share one process: after one fails, the next logs into its own W&B run."""
    first, second = tmp_path / "first", tmp_path / "second"
    failing = Experiment(composed("algo=npg", "iterations=2", *TINY, "wandb=true"), first)

    def update(batch):
        raise RuntimeError("the update broke")

    failing.agent.update = update
    with pytest.raises(RuntimeError, match="the update broke"):
        failing.run()
    claim_run_folder(first).close()  # released
    summary = Experiment(composed("algo=npg", "iterations=1", *TINY, "wandb=true"), second).run()
    assert summary["iterations"] == 1
    (run,) = (second / "wandb").glob("offline-run-*")
    assert run.name.rsplit("-", 1)[1] != failing.log.wandb_id
    assert (run / f"run-{run.name.rsplit('-', 1)[1]}.wandb").stat().st_size > 0


@needs_shared
def test_a_run_extended_then_cut_off_is_no_longer_finished_at_its_first_length(tmp_path):
    """A run ended at 1, resumed for 3 and cut off before its next checkpoint: a sweep asking for 1 again
    ends it at 1 once more (config and summary agree, the report counts it), not with the stale summary."""
    from dexrl.report.runs import read_run

    run = tmp_path / "run"
    Experiment(composed("algo=npg", "iterations=1", "checkpoint_every=5", *TINY), run).run()
    extended = Experiment(composed("algo=npg", "iterations=3", "checkpoint_every=5", "resume=true", *TINY), run)

    def update(batch):
        raise RuntimeError("cut off")

    extended.agent.update = update
    with pytest.raises(RuntimeError, match="cut off"):
        extended.run()
    assert json.loads((run / "config.json").read_text())["iterations"] == 3 and not read_run(run).finished
    again = Experiment(composed("algo=npg", "iterations=1", "checkpoint_every=5", "resume=true", *TINY), run)
    assert again.finished is None
    assert again.run()["iterations"] == 1
    assert json.loads((run / "config.json").read_text())["iterations"] == 1 and read_run(run).finished


@needs_shared
def test_a_metrics_line_damaged_by_a_crash_is_dropped_on_resume(tmp_path):
    run = tmp_path / "run"
    Experiment(composed("algo=npg", "iterations=1", "checkpoint_every=1", *TINY), run).run()
    success = run / "metrics" / "scalars" / "train" / "success_rate.csv"
    with open(success, "ab") as f:
        f.write(b"2,0.5\n\x00\x00\x00")  # a row past the checkpoint, then a tail a power cut zero-filled
    with pytest.warns(UserWarning, match=re.escape(f"{success}: dropped 1 damaged line(s) on resume")):
        Experiment(composed("algo=npg", "iterations=2", "checkpoint_every=1", "resume=true", *TINY), run).run()
    assert [line.split(",")[0] for line in success.read_text().splitlines()] == ["1", "2"]
    assert success.read_text().splitlines()[1] != "2,0.5"  # the resumed iteration's own row


@needs_shared
def test_rows_of_an_attempt_that_crashed_before_its_first_checkpoint_are_dropped(tmp_path):
    """Its work is lost and redone, so its rows would be logged twice (torchrl's CSVLogger appends)."""
    run = tmp_path / "run"
    stale = run / "metrics" / "scalars" / "eval" / "success_rate.csv"
    stale.parent.mkdir(parents=True)
    stale.write_text("0,0.5\n")  # iteration 0 logged, then killed before its checkpoint was written
    Experiment(composed("algo=npg", "iterations=1", "resume=true", *TINY), run).run()
    assert [line.split(",")[0] for line in stale.read_text().splitlines()] == ["0", "1"]
    assert stale.read_text().splitlines()[0] != "0,0.5"


@needs_shared
def test_an_attempt_that_failed_before_its_first_checkpoint_leaves_no_second_wandb_run(tmp_path):
    """Its W&B run would be synced beside the one that redoes its work; the run folder keeps one."""
    run = tmp_path / "run"
    failing = Experiment(composed("algo=npg", "iterations=2", "checkpoint_every=100", *TINY, "wandb=true"), run)
    failing._evaluate = lambda: (_ for _ in ()).throw(RuntimeError("the evaluation broke"))  # at iteration 0
    with pytest.raises(RuntimeError, match="the evaluation broke"):
        failing.run()
    assert not list((run / "checkpoints").glob("*.pt"))
    assert [r.name.rsplit("-", 1)[1] for r in (run / "wandb").glob("offline-run-*")] == [failing.log.wandb_id]
    again = Experiment(composed("algo=npg", "iterations=1", "checkpoint_every=100", "resume=true", *TINY, "wandb=true"),
                       run)
    again.run()
    (kept,) = (run / "wandb").glob("offline-run-*")
    assert kept.name.rsplit("-", 1)[1] == again.log.wandb_id
    assert (kept / f"run-{again.log.wandb_id}.wandb").stat().st_size > 0


@needs_shared
def test_the_seed_fixes_a_run_and_another_seed_gives_another(tmp_path):
    runs = {name: tmp_path / name for name in ("a", "b", "other")}
    for name, run in runs.items():
        seed = "seed=4" if name == "other" else "seed=3"
        Experiment(composed("algo=dapg", "iterations=1", seed, *TINY), run).run()
    a, b, other = (metrics(run) for run in runs.values())
    assert a and a == b
    assert a["train/return.csv"] != other["train/return.csv"]
    assert a["bc/loss_last_epoch.csv"] != other["bc/loss_last_epoch.csv"]


@needs_shared
def test_clone_candidates_are_scored_on_rollouts_that_count_as_env_steps(tmp_path):
    run = tmp_path / "run"
    summary = Experiment(composed("algo=dapg", "algo.bc_candidates=3", "iterations=1", *TINY), run).run()
    assert summary["env_steps"] == 3 * 4 * 200 + 4 * 200  # three scored clones, then one iteration
    scalars = run / "metrics" / "scalars" / "bc"
    assert (scalars / "chosen_candidate.csv").read_text().split(",")[0] == "0"  # logged at iteration 0
    rows = [(scalars / f"candidate{i}_success_rate.csv").read_text() for i in range(3)]
    assert all(r.startswith("0,") for r in rows)


@needs_shared
def test_a_resumed_run_keeps_the_update_threads_it_started_with(tmp_path):
    """threads may change on resume (MuJoCo steps alike on any count), but torch's float sums depend on
    its thread count, so the update keeps the run's first one and the run continues exactly."""
    base = [o for o in TINY if not o.startswith("threads=")] + ["algo=npg", "checkpoint_every=1"]
    Experiment(composed(*base, "iterations=1", "threads=1"), tmp_path / "run").run()
    resumed = Experiment(composed(*base, "iterations=2", "threads=2", "resume=true"), tmp_path / "run")
    seen = []
    update = resumed.agent.update
    resumed.agent.update = lambda batch: seen.append(torch.get_num_threads()) or update(batch)
    try:
        resumed.run()
    finally:
        torch.set_num_threads(1)
    assert seen == [1] and resumed.env.batch.nthread == 2
    state = load_checkpoint(tmp_path / "run" / "checkpoints" / "iter_000002.pt")
    assert state["update_threads"] == 1
    Experiment(composed(*base, "iterations=2", "threads=1"), tmp_path / "whole").run()
    assert metrics(tmp_path / "run") and metrics(tmp_path / "run") == metrics(tmp_path / "whole")
    a, b = (torch.load(tmp_path / r / "policy.pt", weights_only=True)["state_dict"] for r in ("run", "whole"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_write_cut_short_leaves_the_old_file_whole(tmp_path):
    path = tmp_path / "summary.json"
    write_text_atomically(path, '{"iterations": 1}')

    def crash(f):
        f.write('{"iterat')
        raise KeyboardInterrupt  # killed mid-write

    with pytest.raises(KeyboardInterrupt):
        write_atomically(path, crash, mode="w")
    assert path.read_text() == '{"iterations": 1}' and [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_a_full_disk_is_an_os_error_that_names_the_file_and_leaves_the_old_one(tmp_path, monkeypatch):
    """torch.save on a full disk raises RuntimeError("unexpected pos ..."), which would read as dexrl's bug; a
    buffered text write fails only when flushed, on close. Both name the file, and the old one stays."""
    import dexrl._atomic as atomic

    class Full(io.RawIOBase):  # the temporary file, on a disk that fills after 1000 bytes
        def __init__(self, fd):
            self.fd, self.written = fd, 0

        def fileno(self):
            return self.fd

        def writable(self):
            return True

        def write(self, b):
            self.written += len(b)
            if self.written > 1000:
                raise OSError(errno.ENOSPC, "No space left on device")
            return len(b)

        def close(self):
            super().close()
            os.close(self.fd)

    def full_open(fd, mode, **kwargs):
        raw = io.BufferedWriter(Full(fd))
        return raw if "b" in mode else io.TextIOWrapper(raw, **kwargs)

    monkeypatch.setattr(atomic, "open", full_open, raising=False)
    path = tmp_path / "iter_000001.pt"
    path.write_bytes(b"the old checkpoint")
    for write, mode in ((lambda f: torch.save({"x": torch.zeros(10_000)}, f), "wb"),
                        (lambda f: f.write("x" * 2000), "w")):
        with pytest.raises(OSError, match=re.escape(f"cannot write {path}: No space left on device")) as failed:
            write_atomically(path, write, mode)
        assert failed.value.errno == errno.ENOSPC
        assert path.read_bytes() == b"the old checkpoint" and [p.name for p in tmp_path.iterdir()] == [path.name]
    monkeypatch.undo()

    def refused(f):  # an OSError without an errno (h5py's)
        raise OSError("Unable to create file")

    with pytest.raises(OSError) as failed:
        write_atomically(path, refused)
    assert str(failed.value) == f"cannot write {path}: Unable to create file"


@needs_shared  # TINY's one BC epoch reads the door demos
def test_the_metrics_are_on_disk_before_each_checkpoint(tmp_path, monkeypatch):
    """A power cut after checkpoint k must leave the CSV rows up to k, which its resume keeps as written."""
    import dexrl.experiment.experiment as experiment_module
    import dexrl.experiment.run_log as run_log_module

    events = []
    real_fsync, real_save = os.fsync, experiment_module.save_checkpoint
    monkeypatch.setattr(run_log_module.os, "fsync",
                        lambda fd: events.append(os.readlink(f"/proc/self/fd/{fd}")) or real_fsync(fd))
    monkeypatch.setattr(experiment_module, "save_checkpoint",
                        lambda d, it, state: events.append(f"checkpoint {it}") or real_save(d, it, state))
    run = tmp_path / "run"
    Experiment(composed("algo=npg", *TINY, "iterations=2", "checkpoint_every=1"), run).run()
    csvs = {str(p) for p in (run / "metrics" / "scalars").rglob("*.csv")}
    marks = [i for i, e in enumerate(events) if e.startswith("checkpoint")]
    assert [events[i] for i in marks] == ["checkpoint 0", "checkpoint 1", "checkpoint 2"]
    synced = [{e for e in events[start:end] if e.endswith(".csv")} for start, end in zip([0, *marks], marks)]
    assert synced[0] and synced[0] < csvs  # iteration 0 logs its evaluation only
    assert synced[1] == synced[2] == csvs  # then every file, before each checkpoint


def test_a_run_set_up_in_a_folder_removes_the_temporary_files_of_writes_a_crash_cut_off(tmp_path):
    run = tmp_path / "run"
    cut_off = [run / "config.json.k2_x9q0a.tmp", run / "checkpoints" / "iter_000003.pt.__9pbc1_.tmp",
               run / "metrics" / "scalars" / "train" / "success_rate.csv.abc12345.tmp"]
    kept = [run / "notes.tmp", run / "checkpoints" / "iter_backup.pt", run / "wandb" / "x.abcdefgh.tmp"]
    for path in cut_off + kept:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"x")
    claim_run_folder(run).close()  # claimed, not set up yet: a refused resume leaves the files as they were
    assert all(p.exists() for p in cut_off + kept)
    Experiment(composed("algo=npg", "iterations=1", *TINY, "algo.bc_epochs=0"), run)  # set up: a run trains there
    assert [p.exists() for p in cut_off + kept] == [False] * 3 + [True] * 3


def test_two_writers_of_one_file_each_leave_it_whole(tmp_path):
    """A second writer of the same path while the first is mid-write (two dexrl-eval runs started in the same
    second share a folder): the file ends as the later rename's, whole, with the permissions open() gives."""
    path = tmp_path / "episodes.json"

    def slow(f):
        f.write('{"writer": "A", ')
        write_text_atomically(path, '{"writer": "B", "episodes": 100, "success_rate": 0.93}\n')
        f.write('"n": 5}\n')

    write_atomically(path, slow, mode="w")
    assert path.read_text() == '{"writer": "A", "n": 5}\n' and [p.name for p in tmp_path.iterdir()] == [path.name]
    plain = tmp_path / "plain"
    plain.write_text("")
    assert path.stat().st_mode == plain.stat().st_mode


@needs_shared
def test_a_run_whose_demo_file_was_made_again_is_refused_on_resume_and_goes_on_with_its_own_anywhere(tmp_path):
    from dexrl.demos import save_demos

    demos, path, run = load_demos(DOOR_DEMOS, "door"), tmp_path / "door-demos.hdf5", tmp_path / "run"
    save_demos(path, demos[:5], "door")
    args = ["algo=dapg", "checkpoint_every=1", *TINY, f"demos.path={path}"]
    Experiment(composed(*args, "iterations=1"), run).run()
    save_demos(path, demos[:4], "door")  # the same file name, other demos
    earlier = [run / "error.txt", run / "checkpoints" / "iter_000002.pt.k2_x9q0a.tmp"]  # a failure, a cut-off write
    for leftover in earlier:
        leftover.write_text("an earlier attempt's")
    with pytest.raises(RunRefused, match=re.escape(f"resume=true in {run}, but the demos in {path} are not those "
                                                   "the run trained on (their observations, actions, rewards or "
                                                   "initial states differ: SHA-256 ")):
        Experiment(composed(*args, "iterations=2", "resume=true"), run)
    assert latest_checkpoint(run / "checkpoints").name == "iter_000001.pt"  # nothing done, nothing lost
    assert all(leftover.exists() for leftover in earlier)  # the folder's run is as it was: not its to clear
    save_demos(path, demos[:5], "door")  # written again with its own demos: their contents are what counts
    assert Experiment(composed(*args, "iterations=2", "resume=true"), run).run()["iterations"] == 2
    assert not any(leftover.exists() for leftover in earlier)  # the run that trained there cleared them
    moved = tmp_path / "elsewhere" / "door.hdf5"  # the same demos in another place (a cluster's data folder)
    moved.parent.mkdir()
    path.rename(moved)
    again = Experiment(composed(*args, "iterations=3", "resume=true", f"demos.path={moved}"), run).run()
    assert again["iterations"] == 3 and json.loads((run / "config.json").read_text())["demos"]["path"] == str(moved)
    save_demos(moved, demos[:4], "door")  # made again where the finished run's config points
    with pytest.raises(RunRefused, match="are not those the run trained on"):  # a sweep must not count it done
        Experiment(composed(*args, "iterations=3", "resume=true", f"demos.path={moved}"), run)
    moved.unlink()  # removed since the run ended: it is still done
    assert Experiment(composed(*args, "iterations=3", "resume=true", f"demos.path={moved}"), run).run() == again
    save_demos(moved, demos[:5], "door")
    other = save_demos(tmp_path / "other.hdf5", demos[:4], "door")
    with pytest.raises(RunRefused, match="are not those the run trained on"):  # finished, but not on these
        Experiment(composed(*args, "iterations=3", "resume=true", f"demos.path={other}"), run).run()
    copy = save_demos(tmp_path / "copy.hdf5", demos[:5], "door")
    done = Experiment(composed(*args, "iterations=3", "resume=true", f"demos.path={copy}"), run).run()
    assert {k: v for k, v in done.items() if k != "versions"} == {k: v for k, v in again.items() if k != "versions"}
    Experiment(composed(*args, "iterations=3", "resume=true", f"demos.path={moved}"), run).run()  # back in place
    with pytest.raises(RunRefused, match=r"differs from the saved one in: seed \(only iterations, progress, resume, "
                                         r"threads may change, and demos.path to the same demos; "):
        Experiment(composed(*args, "iterations=4", "resume=true", "seed=3", f"demos.path={moved}"), run)
    latest = latest_checkpoint(run / "checkpoints")
    state = load_checkpoint(latest)
    del state["demos_sha256"]  # as dexrl wrote checkpoints before it recorded the demos' contents
    torch.save(state, latest)
    path.write_bytes(moved.read_bytes())
    with pytest.raises(RunRefused, match=r"differs from the saved one in: demos.path \(a checkpoint from before"):
        Experiment(composed(*args, "iterations=4", "resume=true", f"demos.path={path}"), run).run()
    resumed = Experiment(composed(*args, "iterations=4", "resume=true", f"demos.path={moved}"), run)
    assert resumed.run()["iterations"] == 4


@needs_shared
def test_a_run_whose_config_file_is_unreadable_is_refused_by_name_on_resume(tmp_path):
    base = ["algo=npg", "checkpoint_every=1", *TINY]
    Experiment(composed(*base, "iterations=1"), tmp_path / "run").run()
    config = tmp_path / "run" / "config.json"
    config.write_text(config.read_text()[:40])
    with pytest.raises(RunRefused, match=re.escape(f"resume=true in {tmp_path / 'run'}, but its config {config} "
                                                   "cannot be read (")) as refused:
        Experiment(composed(*base, "iterations=2", "resume=true"), tmp_path / "run")
    # Hydra's copy of the config is the refused command's own, no record of the run to restore from
    assert "its .hydra/config.yaml is this command's" in str(refused.value)


def test_the_summary_names_the_versions_that_did_the_work_not_a_resume_that_did_none(tmp_path, monkeypatch):
    """Cut off between its last checkpoint and its summary, then resumed after an upgrade: the summary it
    writes without training names the versions that trained it; a resume that trains names the new ones."""
    import dexrl.experiment.experiment as experiment_module

    run, args = tmp_path / "run", ["algo=npg", "checkpoint_every=1", *TINY, "algo.bc_epochs=0"]
    trained = Experiment(composed(*args, "iterations=1"), run).run()["versions"]
    (run / "summary.json").unlink()  # as a crash after the final checkpoint leaves it
    upgraded = {**trained, "mujoco": "99.0.0"}
    monkeypatch.setattr(experiment_module, "package_versions", lambda: dict(upgraded))
    assert Experiment(composed(*args, "iterations=1", "resume=true"), run).run()["versions"] == trained
    assert Experiment(composed(*args, "iterations=2", "resume=true"), run).run()["versions"] == upgraded


@needs_shared  # TINY's one BC epoch reads the door demos
def test_a_finished_run_whose_checkpoints_were_deleted_is_kept(tmp_path):
    """Checkpoints removed to save space: running it again, or on to more iterations, would start afresh and
    wipe its metrics; refused instead, and the same command with resume=true still returns its summary."""
    run = tmp_path / "run"
    summary = Experiment(composed("algo=npg", *TINY, "iterations=1"), run).run()
    shutil.rmtree(run / "checkpoints")
    kept = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    for args in (["iterations=1"], ["iterations=2", "resume=true"]):
        with pytest.raises(RunRefused, match=re.escape(f"run folder {run} holds a finished run (its summary.json) "
                                                       "and no checkpoint to continue it from")):
            Experiment(composed("algo=npg", *TINY, *args), run)
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == kept
    assert Experiment(composed("algo=npg", *TINY, "iterations=1", "resume=true"), run).run() == summary


@needs_shared  # TINY's one BC epoch reads the door demos
def test_resume_in_a_folder_without_checkpoints_says_it_starts_again(tmp_path, caplog):
    """A run cut off before its first checkpoint: resume=true starts it again, and says so; in a new folder
    (a sweep's jobs run with resume=true) there is nothing to say."""
    with caplog.at_level(logging.INFO, logger="dexrl"):
        Experiment(composed("algo=npg", *TINY, "iterations=1", "resume=true"), tmp_path / "new")
    assert "holds no checkpoint" not in caplog.text
    with caplog.at_level(logging.INFO, logger="dexrl"):
        Experiment(composed("algo=npg", *TINY, "iterations=1", "resume=true"), tmp_path / "new")
    assert f"resume=true, but {tmp_path / 'new'} holds no checkpoint: starting the run again" in caplog.text


@needs_shared
def test_a_checkpoint_of_another_run_or_not_of_a_run_is_refused_by_name_on_resume(tmp_path):
    """A user's copy under another name is no checkpoint; a policy file or another algorithm's checkpoint put
    in a checkpoint's place is refused, naming it and the one to fall back on."""
    base = ["algo=npg", "checkpoint_every=1", *TINY, "algo.bc_epochs=0"]
    Experiment(composed(*base, "iterations=2"), tmp_path / "run").run()
    ddpg = [o for o in TINY if not o.startswith("algo.")] + ["algo=ddpg", "algo.hidden_sizes=[16,16]",
                                                             "algo.batch_size=16", "algo.update_to_data=0.02"]
    Experiment(composed(*ddpg, "iterations=1"), tmp_path / "ddpg").run()
    checkpoints = tmp_path / "run" / "checkpoints"
    first, latest = sorted(checkpoints.glob("iter_*.pt"))
    (checkpoints / "iter_backup.pt").write_bytes(latest.read_bytes())  # ignored: not iter_<digits>.pt
    assert latest_checkpoint(checkpoints) == latest
    resume = composed(*base, "iterations=3", "resume=true")
    latest.write_bytes((tmp_path / "run" / "policy.pt").read_bytes())
    with pytest.raises(ValueError, match=re.escape(
            f"checkpoint {latest} is not a dexrl run's checkpoint (it has no iteration, env_steps, wall_time, "
            f"history, started, agent, torch_rng, env_rng, eval_env_rng, wandb_id): remove it to resume from the "
            f"one before, {first}")):
        Experiment(resume, tmp_path / "run")
    latest.write_bytes(latest_checkpoint(tmp_path / "ddpg" / "checkpoints").read_bytes())
    with pytest.raises(ValueError, match=re.escape(f"checkpoint {latest} does not fit this run's npg agent on door (")):
        Experiment(resume, tmp_path / "run")
    latest.unlink()
    assert Experiment(resume, tmp_path / "run").run()["iterations"] == 3  # from the one before


@needs_shared
def test_the_update_gets_the_runs_cores_and_sampling_gets_torch_threads_back(tmp_path):
    overrides = [o for o in TINY if not o.startswith("threads=")] + ["iterations=1", "threads=2"]
    ex = Experiment(composed("algo=npg", *overrides), tmp_path / "run")
    seen = []
    update = ex.agent.update
    ex.agent.update = lambda batch: seen.append(torch.get_num_threads()) or update(batch)
    try:
        ex.run()
        assert seen == [2] and torch.get_num_threads() == 1  # torch_threads: 1 while sampling
    finally:
        torch.set_num_threads(1)


@needs_shared
def test_a_run_saved_before_demos_name_or_an_algo_setting_existed_still_resumes(tmp_path):
    run = tmp_path / "run"
    Experiment(composed("algo=dapg", "iterations=1", *TINY), run).run()
    saved = json.loads((run / "config.json").read_text())
    del saved["demos"]["name"]  # as dexrl wrote it before the key existed
    del saved["algo"]["bc_candidates"]  # likewise: the run had its default, one clone
    (run / "config.json").write_text(json.dumps(saved))
    summary = Experiment(composed("algo=dapg", "iterations=2", "resume=true", *TINY), run).run()
    assert summary["iterations"] == 2
    assert json.loads((run / "config.json").read_text())["demos"]["name"] == "human"


def test_a_saved_algo_section_of_no_known_family_keeps_its_recorded_demos():
    """Another tool's run (td3 shares keys with DDPG, which reads no demos): the report trusts its record."""
    saved = {"algo": {"name": "td3", "batch_size": 256, "policy_noise": 0.2}, "demos": {"name": "expert"}}
    assert recorded_demos_name(saved) == "expert"


@needs_shared
def test_a_run_without_demos_records_none_and_resumes_an_older_record_of_the_default(tmp_path):
    run = tmp_path / "run"
    no_bc = [*TINY, "algo.bc_epochs=0"]  # plain NPG: reads no demos
    Experiment(composed("algo=npg", "demos=human", "iterations=1", *no_bc), run).run()
    saved = json.loads((run / "config.json").read_text())
    assert saved["demos"] == {"name": "none", "source": "none", "path": None}
    assert recorded_demos_name(saved) == "none"
    saved["demos"] = {"name": "human", "source": "file", "path": "demos.pickle"}  # as older dexrl recorded npg
    (run / "config.json").write_text(json.dumps(saved))
    assert recorded_demos_name(saved) == "none"  # the report files it with NPG's other runs
    summary = Experiment(composed("algo=npg", "iterations=2", "resume=true", *no_bc), run).run()
    assert summary["iterations"] == 2
    assert json.loads((run / "config.json").read_text())["demos"]["name"] == "none"


@needs_shared
def test_a_run_folder_that_another_run_holds_is_refused_before_any_work(tmp_path):
    run = tmp_path / "run"
    held = claim_run_folder(run)  # as a parallel sweep job with the same folder would
    with pytest.raises(ValueError, match=f"run folder {run} is in use by another running dexrl process"):
        Experiment(composed("algo=npg", "iterations=1", *TINY), run)
    assert sorted(p.name for p in run.iterdir()) == ["run.lock"]  # nothing written
    held.close()
    assert Experiment(composed("algo=npg", "iterations=1", *TINY), run).run()["iterations"] == 1
    claim_run_folder(run).close()  # a finished run lets go of its folder


def test_a_run_folder_that_the_report_probes_for_an_instant_is_still_claimed(tmp_path, monkeypatch):
    """dexrl-report takes run.lock shared for an instant to see whether a trainer holds it: a run
    starting then waits it out instead of refusing its folder."""
    tmp_path.joinpath("run.lock").touch()
    probe = open(tmp_path / "run.lock")
    fcntl.flock(probe, fcntl.LOCK_SH)
    waits = []

    def probe_ends_during_the_wait(seconds):  # the report lets go while the run waits between its tries
        waits.append(seconds)
        probe.close()

    monkeypatch.setattr(time, "sleep", probe_ends_during_the_wait)  # the one that claim_run_folder calls
    held = claim_run_folder(tmp_path)
    assert waits == [0.1]  # refused once while the probe held the lock, then took it
    with open(tmp_path / "run.lock") as other, pytest.raises(BlockingIOError):
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
    held.close()


def test_iterations_to_90_counts_rl_iterations_only():
    history = [{"iteration": 0, "eval/success_rate": 0.95}, {"iteration": 1, "train/success_rate": 0.5},
               {"iteration": 2, "train/success_rate": 0.91, "eval/success_rate": 0.8},
               {"iteration": 3, "train/success_rate": 0.2, "eval/success_rate": 0.9}]
    assert first_iteration_reaching(history, "train/success_rate") == 2
    assert first_iteration_reaching(history, "eval/success_rate") == 3
    assert first_iteration_reaching(history[:2], "train/success_rate") is None


def test_exactly_90_percent_counts_as_reaching_90():
    def stats(successes: int) -> EpisodeStats:
        success = torch.arange(200) < successes
        return EpisodeStats(success, torch.zeros(200), torch.full((200,), 200), success.long())

    assert stats(180).success_rate == 0.9  # not float32's 0.89999998
    rows = [{"iteration": 1, "train/success_rate": stats(179).success_rate},
            {"iteration": 2, "train/success_rate": float(torch.tensor(0.9))},  # a float32 record of an older run
            {"iteration": 3, "train/success_rate": stats(180).success_rate}]
    assert first_iteration_reaching(rows, "train/success_rate") == 2
    assert first_iteration_reaching(rows[2:], "train/success_rate") == 3
    assert first_iteration_reaching(rows[:1], "train/success_rate") is None


@needs_shared  # TINY's one BC epoch reads the door demos
@pytest.mark.parametrize("signum, code, what", [(signal.SIGINT, 130, "interrupted"),
                                                 (signal.SIGTERM, 143, "stopped by SIGTERM")])
def test_ctrl_c_and_sigterm_say_which_checkpoint_is_kept_and_how_to_go_on(tmp_path, signum, code, what):
    """Ctrl-C stops at once; SIGTERM at the end of the iteration, which it checkpoints (none was due)."""
    every, first = (1, "iter_000001.pt") if signum == signal.SIGINT else (100, "iter_000000.pt")
    args = ["algo=npg", "iterations=5", f"checkpoint_every={every}", *TINY, f"hydra.run.dir={tmp_path}"]
    proc = subprocess.Popen([sys.executable, "-m", "dexrl.cli.train", *args], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, preexec_fn=as_from_a_terminal)
    deadline = time.time() + 300
    while not (tmp_path / "checkpoints" / first).exists() and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signum)
    try:
        stderr = proc.communicate(timeout=120)[1]
    finally:
        proc.kill()
    assert proc.returncode == code and "Traceback" not in stderr, stderr
    kept = re.search(rf"dexrl: {what}; its latest checkpoint, of iteration (\d), is (\S+): `(dexrl [^`]+)` "
                     r"continues from there", stderr)
    assert kept and Path(kept[2]).is_file()
    assert Path(kept[2]).name == f"iter_{int(kept[1]):06d}.pt" and 1 <= int(kept[1]) < 5
    command = shlex.split(kept[3])  # as printed: the run's own overrides, resume=true and its folder
    assert command == ["dexrl", *args[:-1], "resume=true", f"hydra.run.dir={tmp_path}"]
    if signum == signal.SIGTERM:  # the iterations logged are the ones checkpointed; the command continues them
        rows = (tmp_path / "metrics" / "scalars" / "train" / "success_rate.csv").read_text().splitlines()
        assert len(rows) == int(kept[1])
        resumed = train_cli(*command[1:])
        assert resumed.returncode == 0, resumed.stderr
        assert json.loads((tmp_path / "summary.json").read_text())["iterations"] == 5
        assert f"versions=mujoco=={mujoco.__version__},torch=={torch.__version__}," in resumed.stdout  # summary line
        kept_files = sorted(p.name for p in (tmp_path / "checkpoints").glob("iter_*.pt"))
        assert kept_files == [f"iter_{int(kept[1]):06d}.pt", "iter_000005.pt"]  # the newest two; iteration 0's gone


def test_a_run_stopped_before_its_first_checkpoint_says_so(tmp_path, capsys):
    from dexrl.cli.train import _stopped

    assert _stopped(tmp_path, "interrupted", 130) == 130
    assert capsys.readouterr().err == ("dexrl: interrupted; it had no checkpoint yet: the same command starts it "
                                       "afresh\n")


@pytest.mark.parametrize("folder", ["/tmp/runs/seed0", "/home/me/dexrl (copy)/runs,1", "/x/it's=[1]#", "/a\\b"])
def test_the_printed_resume_command_names_any_run_folder_as_hydra_reads_it_back(folder):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from dexrl.cli.train import _hydra_string

    override = OverridesParser.create().parse_override(f"hydra.run.dir={_hydra_string(folder)}")
    assert override.value() == folder  # not a sweep over the ',' nor a parse error at the '('


@needs_shared  # TINY's one BC epoch reads the door demos
def test_a_run_extended_past_an_end_off_the_evaluation_schedule_goes_on_as_one_run(tmp_path):
    """Ended at 3 with eval.every=2, its last evaluation is off the schedule: extended to 4, the run samples,
    learns and evaluates at 4 as a run asked for 4 at once does, and keeps its evaluation at 3 beside."""
    args = ["algo=npg", "eval.every=2", *[a for a in TINY if not a.startswith("eval.every")]]
    short, whole = tmp_path / "short", tmp_path / "whole"
    Experiment(composed(*args, "iterations=3"), short).run()
    extended = Experiment(composed(*args, "iterations=4", "resume=true"), short).run()
    at_once = Experiment(composed(*args, "iterations=4"), whole).run()

    def without_eval_at_3(files: dict) -> dict:
        return {name: (b"".join(line for line in data.splitlines(keepends=True) if not line.startswith(b"3,"))
                       if name.startswith("eval/") else data) for name, data in files.items()}

    assert metrics(short) != metrics(whole) and without_eval_at_3(metrics(short)) == metrics(whole)
    assert [line.split(",")[0] for line in (short / "metrics/scalars/eval/return.csv").read_text().split()] == \
        ["0", "2", "3", "4"]
    a, b = (torch.load(r / "policy.pt", weights_only=True)["state_dict"] for r in (short, whole))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert {k: v for k, v in extended.items() if k != "wall_time_s"} == {k: v for k, v in at_once.items()
                                                                         if k != "wall_time_s"}


@needs_shared  # TINY's one BC epoch reads the door demos
def test_an_earlier_ends_evaluation_does_not_count_towards_the_extended_runs_n(tmp_path, monkeypatch):
    monkeypatch.setattr(Experiment, "_evaluate", lambda self: {"eval/success_rate": float(self.iteration == 3),
                                                                 "eval/return": 0.0})
    args = ["algo=npg", "eval.every=2", *[a for a in TINY if not a.startswith("eval.every")]]
    short = Experiment(composed(*args, "iterations=3"), tmp_path / "short").run()
    assert short["iterations_to_90_eval"] == 3  # its last evaluation counts
    extended = Experiment(composed(*args, "iterations=4", "resume=true"), tmp_path / "short").run()
    at_once = Experiment(composed(*args, "iterations=4"), tmp_path / "whole").run()
    assert extended["iterations_to_90_eval"] is None and at_once["iterations_to_90_eval"] is None


@needs_shared
def test_killed_run_resumes_to_the_same_end(tmp_path):
    """SIGKILL after the second checkpoint; resume=true ends with the uninterrupted run's metrics and policy."""
    args = ["algo=dapg", "iterations=6", "checkpoint_every=2", *TINY]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert train_cli(*args, f"hydra.run.dir={whole}").returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "dexrl.cli.train", *args, f"hydra.run.dir={cut}"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not (cut / "checkpoints" / "iter_000002.pt").exists() and time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (cut / "summary.json").exists()
    again = train_cli(*args, f"hydra.run.dir={cut}")
    assert again.returncode == 2 and "pass resume=true" in again.stderr
    resumed = train_cli(*args, "resume=true", f"hydra.run.dir={cut}")
    assert resumed.returncode == 0, resumed.stderr
    done = re.search(r"resuming from \S+iter_(\d+)\.pt: iteration (\d+) done", resumed.stdout + resumed.stderr)
    assert done and int(done[1]) == int(done[2]) >= 2  # it went on from a checkpoint, not from the start
    assert metrics(cut) and metrics(cut) == metrics(whole)
    a, b = (torch.load(r / "policy.pt", weights_only=True)["state_dict"] for r in (whole, cut))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    s_whole, s_cut = (json.loads((r / "summary.json").read_text()) for r in (whole, cut))
    assert {k: v for k, v in s_whole.items() if k != "wall_time_s"} == {k: v for k, v in s_cut.items()
                                                                         if k != "wall_time_s"}
    changed = train_cli(*args, "resume=true", "seed=5", "algo.step_size=0.1", f"hydra.run.dir={cut}")
    assert changed.returncode == 2 and "config differs from the saved one in: algo.step_size, seed" in changed.stderr
    latest = cut / "checkpoints" / "iter_000006.pt"
    latest.write_bytes(latest.read_bytes()[:1000])  # a truncated checkpoint: named, with the way out
    broken = train_cli("algo=dapg", "iterations=8", "checkpoint_every=2", *TINY, "resume=true", f"hydra.run.dir={cut}")
    assert broken.returncode == 2 and (f"checkpoint {latest} cannot be read (" in broken.stderr and
                                       f"remove it to resume from the one before, {latest.parent}/iter_000004.pt"
                                       in broken.stderr), broken.stderr
