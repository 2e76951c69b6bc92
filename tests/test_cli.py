"""The command-line tools, run as a user runs them, against the released experts and demos."""

import json
import signal
import subprocess
import sys
import time

import pytest
import torch
from commands import dexrl_command
from shared_data import DOOR_DEMOS, expert, needs_shared
from terminal import as_from_a_terminal

from dexrl.envs import make_env
from dexrl.evaluation import evaluate
from dexrl.policies import load_policy, make_actor


@needs_shared
def test_eval_door_expert_succeeds_and_writes_episodes(tmp_path):
    p = dexrl_command("eval", "task=door", f"policy={expert('door')}", "episodes=100", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    last = p.stdout.strip().splitlines()[-1]
    assert last == "success_rate=1.0000"  # the README's 100 % (the issue asks for >= 0.95)
    (results,) = tmp_path.glob("outputs/eval/door/*/episodes.json")
    data = json.loads(results.read_text())
    assert len(data["per_episode"]) == 100
    assert data["success_rate"] == pytest.approx(float(last.split("=")[1]), abs=1e-4)
    returns = [e["return"] for e in data["per_episode"]]
    assert p.stdout.strip().splitlines()[-2] == f"mean_return={data['mean_return']:.2f}"
    assert data["mean_return"] == pytest.approx(sum(returns) / 100)
    assert all(e["success"] == (e["goal_steps"] > 25) for e in data["per_episode"])
    sparse = dexrl_command("eval", "task=door", f"policy={expert('door')}", "episodes=4", "reward=sparse",
                 f"hydra.run.dir={tmp_path / 'sparse'}", cwd=tmp_path)
    assert sparse.returncode == 0, sparse.stderr
    episodes = json.loads((tmp_path / "sparse" / "episodes.json").read_text())["per_episode"]
    assert all(e["return"] == e["goal_steps"] for e in episodes)  # sparse: 1 at each goal step
    assert all(e["success"] for e in episodes)  # and the expert's episodes still succeed


@needs_shared
@pytest.mark.parametrize("task,episodes,floor", [("hammer", 100, 1.0), ("relocate", 100, 1.0), ("pen", 400, 0.75)])
def test_released_experts_succeed(task, episodes, floor):
    """The paper's experts on this env: every hammer and relocate episode, as the README says (the issue
    asks for >= 0.95). Pen's expert succeeds on about 80 %: Gymnasium-Robotics v1 gives 0.80 over 400
    episodes, this env 0.81 over 800 (docs/results.md)."""
    env = make_env(task, num_envs=100, seed=1)
    net = load_policy(expert(task), env.task.obs_dim, env.task.act_dim)
    stats = evaluate(env, make_actor(net), episodes)
    assert stats.success_rate >= floor
    assert torch.equal(stats.success, stats.goal_steps > env.task.success_steps)
    if task == "pen":  # its rule is 20 goal steps, not the others' 25: some of these episodes (6 here) have 21-25
        assert ((stats.goal_steps > 20) & (stats.goal_steps <= 25)).any()


@needs_shared
def test_replaying_the_human_door_demos_matches_their_returns(tmp_path):
    p = dexrl_command("demos", "replay", "task=door", f"path={DOOR_DEMOS}", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1 + 25 + 1
    assert lines[-1] == "median_ratio=1.0000"  # the README's number (the issue asks for within 3 % of 1)
    demo11 = lines[1 + 11].split()
    assert float(demo11[1]) == pytest.approx(1476.2, abs=0.1) and float(demo11[2]) == pytest.approx(1476.4, abs=0.5)
    # ALGORITHMS.md: only 6 of the 25 human door demos meet the success criterion; they run 223-300 steps, and
    # only 2 meet it within the 200 an episode of the env lasts
    assert lines[0].split()[-2:] == ["success", "in_200"]
    assert [sum(line.split()[k] == "True" for line in lines[1:-1]) for k in (-2, -1)] == [6, 2]


@needs_shared
def test_eval_refuses_bad_policies_clearly(tmp_path):
    missing = dexrl_command("eval", "task=door", "policy=nope.pickle", cwd=tmp_path)
    assert missing.returncode == 2 and "dexrl-eval: error: policy file nope.pickle does not exist" in missing.stderr
    truncated = tmp_path / "truncated.pickle"
    truncated.write_bytes(expert("door").read_bytes()[:1000])
    p = dexrl_command("eval", "task=door", f"policy={truncated}", cwd=tmp_path)
    assert p.returncode == 2 and "truncated.pickle" in p.stderr and "Traceback" not in p.stderr
    wrong = dexrl_command("eval", "task=pen", f"policy={expert('door')}", cwd=tmp_path)
    assert wrong.returncode == 2
    assert "takes observations of size 39, the task gives 45" in wrong.stderr
    from dexrl.policies import GaussianMLP, save_policy

    save_policy(GaussianMLP(39, 5), tmp_path / "five_actions.pt")
    outputs = dexrl_command("eval", "task=door", f"policy={tmp_path / 'five_actions.pt'}", cwd=tmp_path)
    assert outputs.returncode == 2 and "outputs actions of size 5, the task expects 28" in outputs.stderr
    task = dexrl_command("eval", "task=drawer", f"policy={expert('door')}", cwd=tmp_path)
    assert task.returncode != 0
    assert "Could not find 'task/drawer'" in task.stderr and "Available options in 'task'" in task.stderr
    assert not list(tmp_path.glob("outputs/eval/*/*/episodes.json"))


def test_help_gives_the_usage_and_the_groups_each_command_reads(tmp_path):
    train = dexrl_command("train", "algo=npg", "--help", cwd=tmp_path)
    assert train.returncode == 0 and train.stdout.startswith("dexrl [group=option ...] [key=value ...]: one training")
    groups = train.stdout.split("== Configuration groups ==")[1].split("== Config ==")[0].strip().splitlines()[2:]
    assert groups == ["algo: bc, bc_rl, dapg, dapg_released, dapg_tuned, ddpg, ddpgfd, npg",
                      "demos: expert, human, minari, none", "reward: shaped, sparse",
                      "task: door, hammer, pen, relocate", "hydra/launcher: local, parallel, slurm"]  # not the schemas behind the algo options
    assert "\nalgo:\n  name: npg\n" in train.stdout  # the config as composed with the overrides
    evaluation = dexrl_command("eval", "--help", cwd=tmp_path)
    assert evaluation.returncode == 0 and evaluation.stdout.startswith("dexrl-eval task=door policy=PATH episodes=100")
    assert "\ntask: door, hammer, pen, relocate\nreward: shaped, sparse\n\n== Config ==" in evaluation.stdout
    assert "algo:" not in evaluation.stdout  # eval reads no algo
    generate = dexrl_command("demos", "generate", "--help", cwd=tmp_path)
    assert generate.returncode == 0 and generate.stdout.startswith("dexrl-demos COMMAND key=value...")
    assert "\ntask: door, hammer, pen, relocate\n\n== Config ==" in generate.stdout
    assert "algo:" not in generate.stdout


def test_a_required_value_left_out_is_named_with_how_to_give_it(tmp_path):
    for command, key in (("eval", "policy"), ("demos", "path")):
        p = dexrl_command(command, *(["replay"] if command == "demos" else []), "task=door", cwd=tmp_path)
        assert p.returncode == 2 and f"error: {key} is required: give it on the command line ({key}=...)" in p.stderr
    assert not list(tmp_path.glob("outputs/eval/*/*/episodes.json"))


def test_a_run_folder_that_cannot_be_made_is_refused_before_hydra_makes_it(tmp_path):
    """A file where the folder should be: one line naming the setting, not Hydra's traceback from mkdir."""
    blocker = tmp_path / "afile"
    blocker.write_text("a user's file\n")
    for command, *args, key in (("train", "iterations=1", f"hydra.run.dir={blocker}/run", "hydra.run.dir"),
                                ("train", "-m", "seed=0,1", f"hydra.sweep.dir={blocker}", "hydra.sweep.dir"),
                                ("eval", "policy=x", f"hydra.run.dir={blocker}", "hydra.run.dir"),
                                ("demos", "replay", "path=x", f"hydra.run.dir={blocker}/replay", "hydra.run.dir")):
        p = dexrl_command(command, *args, cwd=tmp_path)
        prog = {"train": "dexrl", "eval": "dexrl-eval", "demos": "dexrl-demos"}[command]
        assert p.returncode == 2 and p.stderr.startswith(f"{prog}: error: {key}="), p.stderr
        assert p.stderr.endswith(f": {blocker} is a file, not a folder to write into\n"), p.stderr
    assert blocker.read_text() == "a user's file\n" and sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
    for args in (["iterations=1", "algo.name=../../x"], ["-m", "seed=0,1", "algo.name=../../x"],
                 ["-m", "algo.name=ok,../../x"]):  # a name that would nest the run where nothing looks; swept too
        p = dexrl_command("train", *args, cwd=tmp_path)
        assert p.returncode == 2 and p.stderr == ("dexrl: error: algo.name must be a plain name (letters, digits, _, "
                                                  "- and .; it names the run's folder), got '../../x'\n"), p.stderr
    for key in ("hydra.run.dir", "hydra.sweep.dir"):  # empty: Hydra would write into the current folder
        p = dexrl_command("train", *(["-m", "seed=0,1"] if "sweep" in key else []), f"{key}=", cwd=tmp_path)
        assert p.returncode == 2 and p.stderr == f"dexrl: error: {key} must name a folder, got ''\n", p.stderr
    long = tmp_path / ("a" * 300) / "run"
    p = dexrl_command("train", f"hydra.run.dir={long}", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr == f"dexrl: error: hydra.run.dir={long}: File name too long\n", p.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # no outputs/ either


def test_a_key_added_to_algo_is_named_by_the_run_not_lost_in_its_folders_name(tmp_path):
    """The default run folder's name reads the whole algo section (does it read demos?): a key of no algorithm
    family must not break it, so that the run refuses the key itself, with the closest setting."""
    for algo, closest, folder in (("dapg", "step_size", "door-dapg-sparse-expertdemos"),
                                  ("ddpg", "batch_size", "door-ddpg-sparse")):  # DDPG reads no demos
        p = dexrl_command("train", f"algo={algo}", "reward=sparse", "demos=expert", "+algo.step_sizee=0.1",
                          cwd=tmp_path)
        assert p.returncode == 2 and p.stderr.startswith(
            f"dexrl: error: unknown key algo.step_sizee (did you mean algo.{closest}?)"), p.stderr
        assert (tmp_path / "outputs" / "runs" / folder / "seed0").is_dir()  # named as without the key


def test_the_folder_check_leaves_hydras_own_interpolations_as_hydra_resolves_them(tmp_path):
    """${hydra:...} in a run folder resolves (Hydra's config is set for the check), and a sweep's ${now:...}
    subfolders stay one per job (the check resolves a copy, whose cached time the jobs do not share)."""
    run = dexrl_command("train", "iterations=-1", f"hydra.run.dir={tmp_path}/runs/${{hydra:runtime.choices.algo}}",
                        cwd=tmp_path)
    assert run.returncode == 2 and "dexrl: error: iterations must be >= 0, got -1" in run.stderr  # the run's own
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["dapg_tuned"]
    dexrl_command("train", "-m", "seed=0,1", "iterations=-1", f"hydra.sweep.dir={tmp_path}/sweep",
                  "hydra.sweep.subdir=${now:%H-%M-%S-%f}", cwd=tmp_path)
    assert len([p for p in (tmp_path / "sweep").iterdir() if p.is_dir()]) == 2


def test_demos_cli_refuses_unknown_command_and_bad_files(tmp_path):
    p = dexrl_command("demos", "replya", cwd=tmp_path)
    assert p.returncode == 2 and "expected a command (replay, generate), got 'replya'" in p.stderr
    bare = dexrl_command("demos", cwd=tmp_path)
    assert bare.returncode == 2 and "expected a command (replay, generate), got nothing" in bare.stderr
    usage = dexrl_command("demos", "--help", cwd=tmp_path)
    assert usage.returncode == 0 and usage.stdout.startswith("dexrl-demos COMMAND key=value...")
    bad = tmp_path / "bad.pickle"
    bad.write_bytes(b"not a pickle")
    p = dexrl_command("demos", "replay", "task=door", f"path={bad}", cwd=tmp_path)
    assert p.returncode == 2 and "bad.pickle" in p.stderr and "Traceback" not in p.stderr
    p = dexrl_command("demos", "replay", "task=door", f"path={bad}", "skip=-1", cwd=tmp_path)
    assert p.returncode == 2 and "skip must be >= 0 (leading steps left out of both returns), got -1" in p.stderr
    p = dexrl_command("demos", "replay", "task=door", f"path={bad}", "threads=-1", cwd=tmp_path)
    assert p.returncode == 2 and "threads must be >= 0 (0: all cores), got -1" in p.stderr  # before the file is read
    p = dexrl_command("demos", "replay", "task=door", f"path={bad}", "task.size_scale=1.2", cwd=tmp_path)
    assert p.returncode == 2 and "task.size_scale must be 1 for door, got 1.2" in p.stderr  # likewise


@needs_shared
def test_replay_refuses_a_skip_past_the_shortest_demo(tmp_path):
    p = dexrl_command("demos", "replay", "task=door", f"path={DOOR_DEMOS}", "skip=5000", cwd=tmp_path)
    assert p.returncode == 2 and "skip must be below the shortest demo's length, 223, got 5000" in p.stderr


@needs_shared
def test_demos_of_another_task_are_refused(tmp_path):
    p = dexrl_command("demos", "replay", "task=hammer", f"path={DOOR_DEMOS}", cwd=tmp_path)
    assert p.returncode == 2
    assert "observations of size 39 and actions of size 28; task hammer expects 46 and 26" in p.stderr


def test_ctrl_c_in_a_tool_says_interrupted_without_a_traceback(tmp_path):
    from dexrl.policies import GaussianMLP, save_policy

    save_policy(GaussianMLP(39, 28), tmp_path / "policy.pt")
    proc = subprocess.Popen([sys.executable, "-m", "dexrl.cli.eval", "task=door", f"policy={tmp_path / 'policy.pt'}",
                             "episodes=100000", "threads=1", f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, preexec_fn=as_from_a_terminal)
    deadline = time.time() + 120
    while not (tmp_path / "run" / ".hydra" / "config.yaml").exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(2)  # into the episodes
    proc.send_signal(signal.SIGINT)
    try:
        stderr = proc.communicate(timeout=120)[1]
    finally:
        proc.kill()  # not left running (100000 episodes) if it did not stop
    assert proc.returncode == 130 and stderr.strip().splitlines()[-1] == "dexrl-eval: interrupted", stderr
    assert "Traceback" not in stderr
