"""Robustness grids and videos from dexrl-eval, and training on a distribution of objects."""

import csv
import os
import re
import subprocess
import sys
from dataclasses import replace

import imageio.v3 as iio
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from PIL import Image
from commands import REPO, eval_cli, report_cli
from shared_data import expert, needs_shared

from dexrl.cli._hydra import CONF_DIR, register_configs
from dexrl.policy_eval import load_eval_policy, run_eval, run_grid
from dexrl.config import EvalConfig, GridConfig, RenderConfig, TaskConfig
from dexrl.envs import make_env
from dexrl.experiment import Experiment
from dexrl.policies import GaussianMLP, make_actor, save_policy
from dexrl.robustness import robustness_grid
from dexrl.video import caption, record_episodes



def green(frame: np.ndarray) -> int:
    """Pixels clearly green, as the success flag is and nothing else in the scene (the target is pale)."""
    rgb = frame.astype(int)
    return int((rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2]) > 60).sum())


def test_training_on_a_distribution_of_objects_composes(tmp_path):
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            "task=relocate", "task.mass_scale=[0.5,1.5]", "task.size_scale=[0.9,1.1]", "algo=npg",
            "trajectories_per_iter=8", "num_envs=8", "eval.episodes=2", "wandb=false", "progress=false"])
    config = OmegaConf.to_object(cfg)
    assert (config.task.mass_scale, config.task.size_scale) == ([0.5, 1.5], [0.9, 1.1])
    experiment = Experiment(config, tmp_path / "run")
    experiment.env.reset()
    mass, size = experiment.env.mass_scales, experiment.env.size_scales
    assert ((0.5 <= mass) & (mass <= 1.5)).all() and ((0.9 <= size) & (size <= 1.1)).all()
    assert len(set(mass)) == 8 and len(set(size)) == 8  # each simulation its own object


def test_caption_shows_step_and_success_flag():
    dark = np.zeros((96, 128, 3), np.uint8)
    yes, no = caption(dark, 7, 200, True), caption(dark, 7, 200, False)
    assert yes.shape == dark.shape and green(yes) > 20 and green(no) == 0
    assert yes[:10, :60].any() and not yes[60:].any()  # a corner only
    first_line = slice(0, 15)  # 12-pixel text below a 3-pixel pad at this frame size; the flag's line below it
    assert np.array_equal(yes[first_line], no[first_line])  # the step's line does not depend on the flag
    assert not np.array_equal(caption(dark, 8, 200, True)[first_line], yes[first_line])  # but on the step
    assert np.array_equal(caption(dark, 8, 200, True)[18:], yes[18:])  # and the flag's line not on the step


@pytest.fixture(scope="module")
def relocate_eval(tmp_path_factory):
    """2 x 2 grid of the relocate expert (2 episodes per cell) and one 160 x 128 video, in one dexrl-eval."""
    out = tmp_path_factory.mktemp("eval")
    p = eval_cli("task=relocate", f"policy={expert('relocate')}", "episodes=2", "grid.mass=[1,10]",
                 "grid.size=[0.5,1]", "video=true", "render.width=160", "render.height=128", "render.shadows=false",
                 f"hydra.run.dir={out}")
    return p, out


@needs_shared
def test_robustness_grid_writes_csv_and_heatmap(relocate_eval):
    p, out = relocate_eval
    assert p.returncode == 0, p.stderr
    with open(out / "robustness.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    cells = {(float(r["mass_scale"]), float(r["size_scale"])): float(r["success_rate"]) for r in rows}
    # each row names what was scored, so the CSV still says it once copied out of its run folder
    assert {(r["task"], r["policy"], r["policy_file"], r["reward"], r["seed"], r["actions"]) for r in rows} == {
        ("relocate", str(expert("relocate")), str(expert("relocate")), "shaped", "0", "mean action")}
    # the expert holds a ten times heavier ball, but cannot grasp one of half the size
    assert cells == {(1.0, 0.5): 0.0, (1.0, 1.0): 1.0, (10.0, 0.5): 0.0, (10.0, 1.0): 1.0}
    lines = p.stdout.strip().splitlines()
    assert "mass_scale=10 size_scale=0.5 success_rate=0.0000" in lines and lines[-1] == "success_rate=0.5000"
    with Image.open(out / "robustness.png") as image:
        assert image.format == "PNG" and image.size == (480, 340)


@needs_shared
def test_video_decodes_with_the_episodes_frames_and_caption(relocate_eval):
    p, out = relocate_eval
    assert p.returncode == 0, p.stderr
    assert f"video={out / 'video_0.mp4'} success=True length=200" in p.stdout.splitlines()
    frames = iio.imread(out / "video_0.mp4")
    assert frames.shape == (201, 128, 160, 3)  # the first state and each of the 200 steps
    assert frames[100:].std() > 10
    corner = (slice(0, 36), slice(0, 100))  # the caption at this size
    assert green(frames[0][corner]) == 0 and green(frames[-1][corner]) > 10  # "success" by the end


def test_sampled_evaluation_follows_the_seed(tmp_path):
    policy = tmp_path / "door_policy.pt"
    save_policy(GaussianMLP(39, 28, [8]), policy)

    def config(seed):
        return EvalConfig(task=TaskConfig("door"), policy=str(policy), episodes=2, seed=seed, stochastic=True,
                          threads=1)

    def returns(seed, policy=None):
        return [e["return"] for e in run_eval(config(seed), tmp_path / f"seed{seed}", policy)["per_episode"]]

    first = returns(0)
    torch.manual_seed(123)  # whatever torch's state was, the seed decides the action noise
    assert returns(0) == first and returns(1) != first
    loaded = load_eval_policy(config(0))  # read once, as dexrl-eval does for its video, grid and evaluation
    assert returns(1, loaded) != first and returns(0, loaded) == first


def test_an_evaluated_run_folder_names_the_file_it_read_even_if_a_newer_one_comes(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    save_policy(GaussianMLP(39, 28, [8]), run / "policy.pt")
    config = EvalConfig(task=TaskConfig("door"), policy=str(run), episodes=2, threads=1)
    loaded = load_eval_policy(config)
    torch.save({"policy": torch.load(run / "policy.pt", weights_only=True)}, run / "checkpoints" / "iter_000007.pt")
    newer = (run / "policy.pt").stat().st_mtime_ns + 10**9
    os.utime(run / "checkpoints" / "iter_000007.pt", ns=(newer, newer))  # the run resumed and checkpointed meanwhile
    assert run_eval(config, tmp_path / "eval", loaded)["policy_file"] == str(run / "policy.pt")
    assert run_eval(config, tmp_path / "eval2")["policy_file"] == str(run / "checkpoints" / "iter_000007.pt")
    grid = replace(config, grid=replace(config.grid, mass=[1.0]))
    run_grid(grid, tmp_path / "grid", loaded)
    with open(tmp_path / "grid" / "robustness.csv", newline="") as f:
        (row,) = csv.DictReader(f)
    assert (row["policy"], row["policy_file"]) == (str(run), str(run / "policy.pt"))  # as given, as read


def test_a_stochastic_grid_draws_the_same_noise_in_every_cell():
    actor = make_actor(GaussianMLP(39, 28, [8]))
    twins = robustness_grid("door", actor, [1.0, 1.0], [1.0], episodes=2, threads=1, stochastic=True)
    assert twins[0]["mean_return"] == twins[1]["mean_return"]
    mean_action = robustness_grid("door", actor, [1.0], [1.0], episodes=2, threads=1, stochastic=False)
    assert twins[0]["mean_return"] != mean_action[0]["mean_return"]  # the noise is drawn, not dropped


def test_bad_grid_and_video_settings_are_refused(tmp_path):
    policy = tmp_path / "door_policy.pt"
    save_policy(GaussianMLP(39, 28, [8]), policy)
    ranged = EvalConfig(task=TaskConfig("door", mass_scale=[0.5, 1.5]), policy=str(policy), grid=GridConfig(size=[1, 2]))
    with pytest.raises(ValueError, match=r"task.mass_scale is a range \(\[0.5, 1.5\]\): give the grid's values"):
        run_grid(ranged, tmp_path)
    door_sizes = EvalConfig(task=TaskConfig("door"), policy=str(policy), grid=GridConfig(mass=[1, 2], size=[1, 1.2]))
    with pytest.raises(ValueError, match=r"grid.size must be 1 for door, got 1.2: .* \(grid.mass works\)"):
        run_grid(door_sizes, tmp_path)  # before its first cell, (1, 1), is evaluated
    actor = make_actor(GaussianMLP(39, 28, [8]))
    with pytest.raises(ValueError, match=r"video width must be a positive multiple of 16 \(H.264 blocks\), got 100"):
        record_episodes(make_env("door"), actor, tmp_path, width=100)
    camera = eval_cli("task=door", f"policy={policy}", "video=true", "render.camera=top", f"hydra.run.dir={tmp_path}/c")
    assert camera.returncode == 2 and "task door has no camera 'top'; its cameras: fixed, vil_camera" in camera.stderr
    narrow = eval_cli("task=door", f"policy={policy}", "video=true", "render.height=100", f"hydra.run.dir={tmp_path}/h")
    assert narrow.returncode == 2 and ("dexrl-eval: error: render.height must be a positive multiple of 16 "
                                       "(H.264 blocks), got 100") in narrow.stderr
    no_episodes = eval_cli("task=door", f"policy={policy}", "video=true", "episodes=0", f"hydra.run.dir={tmp_path}/z")
    assert no_episodes.returncode == 2 and "dexrl-eval: error: episodes must be >= 1, got 0" in no_episodes.stderr
    assert not list(tmp_path.glob("**/*.mp4")) and not list(tmp_path.glob("**/robustness.*"))
    with pytest.raises(ValueError, match=r"num_envs must be >= 0 \(0: min\(episodes, 100\)\), got -3"):
        run_eval(EvalConfig(task=TaskConfig("door"), policy=str(policy), num_envs=-3), tmp_path)
    for render, expected in ((RenderConfig(episodes=0), "render.episodes must be >= 1, got 0"),
                             (RenderConfig(fps=0), "render.fps must be >= 1, got 0"),
                             (RenderConfig(width=100), "render.width must be a positive multiple of 16")):
        with pytest.raises(ValueError, match=re.escape(expected)):
            load_eval_policy(EvalConfig(task=TaskConfig("door"), policy=str(policy), video=True, render=render))
        load_eval_policy(EvalConfig(task=TaskConfig("door"), policy=str(policy), render=render))  # only read with video


def test_rendering_without_a_headless_backend_says_what_to_set(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    code = ("from pathlib import Path; from dexrl.envs import make_env; from dexrl.policies import GaussianMLP, "
            "make_actor; from dexrl.video import record_episodes; "
            f"record_episodes(make_env('door'), make_actor(GaussianMLP(39, 28, [8])), Path({str(tmp_path)!r}))")
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode != 0 and "set MUJOCO_GL=egl (or osmesa) before importing mujoco" in p.stderr
    policy = tmp_path / "policy.pt"  # dexrl-eval video=true with a backend that cannot render here: one line
    save_policy(GaussianMLP(39, 28, [8]), policy)
    cli = eval_cli("task=door", f"policy={policy}", "video=true", "episodes=1", f"hydra.run.dir={tmp_path / 'eval'}",
                   env={**env, "MUJOCO_GL": "glfw"})
    assert cli.returncode == 2 and "Traceback" not in cli.stderr
    assert "dexrl-eval: error: MuJoCo renders with glfw, which needs a display: set MUJOCO_GL=egl" in cli.stderr
    unknown = eval_cli("task=door", f"policy={policy}", env={**env, "MUJOCO_GL": "foo"})  # mujoco's import refuses it
    assert unknown.returncode == 2 and unknown.stderr == (
        "dexrl-eval: error: MUJOCO_GL=foo is not a renderer MuJoCo knows: egl, osmesa, glx, glfw (egl, headless, "
        "when it is not set)\n")
    report = report_cli("--help", env={**env, "MUJOCO_GL": "foo"})  # no MuJoCo there: not its business
    assert report.returncode == 0 and report.stdout.startswith("usage: dexrl-report")
