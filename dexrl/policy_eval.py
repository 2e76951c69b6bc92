"""dexrl-eval's work on its typed config, without Hydra: the checks, an evaluation, a robustness grid, videos.

Each function takes an EvalConfig and a folder to write to, so that the same
evaluation runs from Python as from the command line.
"""

import json
from pathlib import Path
from typing import NamedTuple

import torch

from ._atomic import write_text_atomically
from .config import EvalConfig, fixed_scale, one_of, refuse_bad_values, seed_check, thread_checks
from .envs import REWARDS, check_scales, make_env
from .evaluation import MAX_EVAL_ENVS, eval_num_envs, evaluate
from .policies import load_task_policy, policy_actor
from .policies.io import policy_file
from .report.grid import write_grid
from .robustness import robustness_grid
from .video import frame_checks, record_episodes

__all__ = ["EvalPolicy", "check_eval", "load_eval_policy", "run_eval", "run_grid", "run_video", "grid_requested"]


class EvalPolicy(NamedTuple):
    """A loaded policy's actor and the file it was read from (a run folder's policy.pt or latest checkpoint,
    resolved once: a run still training may write a newer one while the evaluation runs)."""
    actor: object
    file: Path


def check_eval(cfg: EvalConfig) -> None:
    """Refuse bad values before any episode is run or filmed, naming the key and what was expected."""
    cfg.task.check()
    checks = [
        seed_check(cfg.seed),
        one_of("reward.type", cfg.reward.type, REWARDS),
        (cfg.episodes >= 1, "episodes", ">= 1", cfg.episodes),
        (cfg.num_envs >= 0, "num_envs", f">= 0 (0: min(episodes, {MAX_EVAL_ENVS}))", cfg.num_envs),
        *((not cfg.video or ok, *rest) for ok, *rest in [
            (cfg.render.episodes >= 1, "render.episodes", ">= 1", cfg.render.episodes),
            *frame_checks(cfg.render.width, cfg.render.height, cfg.render.fps, prefix="render.")]),
        *thread_checks(cfg),
    ]
    refuse_bad_values(checks)
    if grid_requested(cfg):
        masses, sizes = _grid_axes(cfg)
        for mass in masses:
            for size in sizes:
                check_scales(cfg.task.name, mass, size, ("grid.mass", "grid.size"))


def grid_requested(cfg: EvalConfig) -> bool:
    """Whether dexrl-eval scores a robustness grid (grid.mass or grid.size given) instead of one evaluation."""
    return bool(cfg.grid.mass or cfg.grid.size)


def load_eval_policy(cfg: EvalConfig) -> EvalPolicy:
    """Checked values and torch's threads; the policy file's actor, its sizes checked against the task's."""
    check_eval(cfg)
    torch.set_num_threads(cfg.torch_threads)
    file = policy_file(cfg.policy)
    return EvalPolicy(policy_actor(load_task_policy(file, cfg.task.name)), file)


def _seeded(cfg: EvalConfig, policy: EvalPolicy | None) -> EvalPolicy:
    """policy (loaded by load_eval_policy if None), torch seeded so that sampled actions follow cfg.seed in
    each of the video, the grid and the evaluation alike."""
    policy = load_eval_policy(cfg) if policy is None else policy
    torch.manual_seed(cfg.seed)
    return policy


def run_eval(cfg: EvalConfig, out_dir: Path, policy: EvalPolicy | None = None) -> dict:
    """Success and return of cfg.episodes episodes; writes episodes.json. policy: load_eval_policy's, if the
    caller has it already."""
    actor, file = _seeded(cfg, policy)
    num_envs = eval_num_envs(cfg.episodes, cfg.num_envs)
    env = make_env(cfg.task.name, num_envs=num_envs, reward=cfg.reward.type, seed=cfg.seed, threads=cfg.threads,
                   mass_scale=cfg.task.mass_scale, size_scale=cfg.task.size_scale)
    stats = evaluate(env, actor, cfg.episodes, stochastic=cfg.stochastic)
    result = {"task": cfg.task.name, "reward": cfg.reward.type, "mass_scale": cfg.task.mass_scale,
              "size_scale": cfg.task.size_scale,
              "policy": str(cfg.policy), "policy_file": str(file), "episodes": cfg.episodes,
              "seed": cfg.seed, "num_envs": num_envs, "stochastic": cfg.stochastic,
              "success_rate": stats.success_rate, "mean_return": stats.mean_return,
              "per_episode": stats.as_records()}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomically(out_dir / "episodes.json", json.dumps(result, indent=1))
    return result


def _grid_axes(cfg: EvalConfig) -> tuple[list[float], list[float]]:
    """The grid's masses and sizes; an axis not given is the task's one fixed scale."""
    why = "give the grid's values for it (grid.mass, grid.size)"
    return (cfg.grid.mass or [fixed_scale("task.mass_scale", cfg.task.mass_scale, why)],
            cfg.grid.size or [fixed_scale("task.size_scale", cfg.task.size_scale, why)])


def run_grid(cfg: EvalConfig, out_dir: Path, policy: EvalPolicy | None = None) -> list[dict]:
    """Success on every grid.mass x grid.size scaling; writes robustness.csv and robustness.png."""
    actor, file = _seeded(cfg, policy)
    masses, sizes = _grid_axes(cfg)
    cells = robustness_grid(cfg.task.name, actor, masses, sizes, cfg.episodes, seed=cfg.seed, reward=cfg.reward.type,
                            threads=cfg.threads, num_envs=cfg.num_envs, stochastic=cfg.stochastic)
    actions = "sampled actions" if cfg.stochastic else "mean action"
    evaluated = {"task": cfg.task.name, "policy": cfg.policy, "policy_file": str(file), "reward": cfg.reward.type,
                 "seed": cfg.seed, "actions": actions}
    write_grid(cells, out_dir, evaluated=evaluated,
               title=f"{cfg.task.name}: {Path(cfg.policy).name}\n{actions}, seed {cfg.seed}, "
                     f"{cfg.episodes} episodes per cell")
    return cells


def run_video(cfg: EvalConfig, out_dir: Path, policy: EvalPolicy | None = None) -> list[dict]:
    """render.episodes videos as video_<k>.mp4: with the mean action, the evaluation's first episodes (same
    seed: simulation k starts as the evaluation's does); with stochastic=true, other draws of the noise."""
    r = cfg.render
    actor = _seeded(cfg, policy).actor
    env = make_env(cfg.task.name, num_envs=r.episodes, reward=cfg.reward.type, seed=cfg.seed, threads=cfg.threads,
                   mass_scale=cfg.task.mass_scale, size_scale=cfg.task.size_scale)
    return record_episodes(env, actor, out_dir, width=r.width, height=r.height, camera=r.camera, fps=r.fps,
                           shadows=r.shadows, stochastic=cfg.stochastic)
