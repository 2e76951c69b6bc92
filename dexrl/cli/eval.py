"""dexrl-eval task=door policy=PATH episodes=100: success of a policy's mean action.

Accepts a dexrl policy file, run checkpoint or run folder, or a released mjrl pickle. Ends
its output with ``success_rate=<fraction>``; writes the per-episode results to
episodes.json in its run folder.

    grid.mass=[0.5,1,1.5] grid.size=[0.8,1,1.2]   success on every object scaling instead:
                                                  robustness.csv and robustness.png; the last
                                                  line is the mean over the grid
    video=true                                    also films render.episodes episodes to
                                                  video_<k>.mp4 (render.width, .camera, ...)
"""

import json
import statistics
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig

from ..config import EvalConfig, fixed_scale, one_of, refuse_bad_values, seed_check, thread_checks
from ..envs import REWARDS, check_scales, check_task, make_env
from ..evaluation import MAX_EVAL_ENVS, eval_num_envs, evaluate
from ..policies import load_task_policy, policy_actor
from ..report.grid import write_grid
from ..robustness import robustness_grid
from ..video import record_episodes
from ._hydra import CONF_DIR, friendly_errors, register_configs, typed_config


def check_eval(cfg: EvalConfig) -> None:
    """Refuse bad values before any episode is run or filmed, naming the key and what was expected."""
    check_task(cfg.task.name)
    check_scales(cfg.task.name, cfg.task.mass_scale, cfg.task.size_scale, names=("task.mass_scale", "task.size_scale"))
    checks = [
        seed_check(cfg.seed),
        one_of("reward.type", cfg.reward.type, REWARDS),
        (cfg.episodes >= 1, "episodes", ">= 1", cfg.episodes),
        (cfg.num_envs >= 0, "num_envs", f">= 0 (0: min(episodes, {MAX_EVAL_ENVS}))", cfg.num_envs),
        (not cfg.video or cfg.render.episodes >= 1, "render.episodes", ">= 1", cfg.render.episodes),
        *[(not cfg.video or (v >= 16 and v % 16 == 0), f"render.{k}", "a positive multiple of 16 (H.264 blocks)", v)
          for k, v in (("width", cfg.render.width), ("height", cfg.render.height))],
        (not cfg.video or cfg.render.fps >= 1, "render.fps", ">= 1", cfg.render.fps),
        *thread_checks(cfg),
    ]
    refuse_bad_values(checks)
    if cfg.grid.mass or cfg.grid.size:
        masses, sizes = _grid_axes(cfg)
        for mass in masses:
            for size in sizes:
                check_scales(cfg.task.name, mass, size, ("grid.mass", "grid.size"))


def load_actor(cfg: EvalConfig):
    """Checked values and torch's threads; the policy file's actor, its sizes checked against the task's."""
    check_eval(cfg)
    torch.set_num_threads(cfg.torch_threads)
    return policy_actor(load_task_policy(cfg.policy, cfg.task.name))


def _seeded(cfg: EvalConfig, actor):
    """actor (loaded by load_actor if None), torch seeded so that sampled actions follow cfg.seed in
    each of the video, the grid and the evaluation alike."""
    actor = load_actor(cfg) if actor is None else actor
    torch.manual_seed(cfg.seed)
    return actor


def run_eval(cfg: EvalConfig, out_dir: Path, actor=None) -> dict:
    """Success and return of cfg.episodes episodes; writes episodes.json. actor: load_actor's, if the
    caller has it already."""
    actor = _seeded(cfg, actor)
    num_envs = eval_num_envs(cfg.episodes, cfg.num_envs)
    env = make_env(cfg.task.name, num_envs=num_envs, reward=cfg.reward.type, seed=cfg.seed, threads=cfg.threads,
                   mass_scale=cfg.task.mass_scale, size_scale=cfg.task.size_scale)
    stats = evaluate(env, actor, cfg.episodes, stochastic=cfg.stochastic)
    result = {"task": cfg.task.name, "reward": cfg.reward.type, "mass_scale": cfg.task.mass_scale,
              "size_scale": cfg.task.size_scale,
              "policy": str(cfg.policy), "episodes": cfg.episodes, "seed": cfg.seed,
              "success_rate": stats.success_rate, "mean_return": stats.mean_return,
              "per_episode": stats.as_records()}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "episodes.json").write_text(json.dumps(result, indent=1))
    return result


def _grid_axes(cfg: EvalConfig) -> tuple[list[float], list[float]]:
    """The grid's masses and sizes; an axis not given is the task's one fixed scale."""
    why = "give the grid's values for it (grid.mass, grid.size)"
    return (cfg.grid.mass or [fixed_scale("task.mass_scale", cfg.task.mass_scale, why)],
            cfg.grid.size or [fixed_scale("task.size_scale", cfg.task.size_scale, why)])


def run_grid(cfg: EvalConfig, out_dir: Path, actor=None) -> list[dict]:
    """Success on every grid.mass x grid.size scaling; writes robustness.csv and robustness.png."""
    actor = _seeded(cfg, actor)
    masses, sizes = _grid_axes(cfg)
    cells = robustness_grid(cfg.task.name, actor, masses, sizes, cfg.episodes, seed=cfg.seed, reward=cfg.reward.type,
                            threads=cfg.threads, num_envs=cfg.num_envs, stochastic=cfg.stochastic)
    write_grid(cells, out_dir, title=f"{cfg.task.name}: {Path(cfg.policy).name}, {cfg.episodes} episodes per cell")
    return cells


def run_video(cfg: EvalConfig, out_dir: Path, actor=None) -> list[dict]:
    """render.episodes videos as video_<k>.mp4: with the mean action, the evaluation's first episodes (same
    seed: simulation k starts as the evaluation's does); with stochastic=true, other draws of the noise."""
    r = cfg.render
    actor = _seeded(cfg, actor)
    env = make_env(cfg.task.name, num_envs=r.episodes, reward=cfg.reward.type, seed=cfg.seed, threads=cfg.threads,
                   mass_scale=cfg.task.mass_scale, size_scale=cfg.task.size_scale)
    return record_episodes(env, actor, out_dir, width=r.width, height=r.height, camera=r.camera, fps=r.fps,
                           shadows=r.shadows, stochastic=cfg.stochastic)


@friendly_errors("dexrl-eval")
def _main(cfg) -> None:
    config: EvalConfig = typed_config(cfg)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    actor = load_actor(config)  # every check, and the policy file read once, before the video (if any) is filmed
    if config.video:
        for v in run_video(config, out_dir, actor):
            print(f"video={v['path']} success={v['success']} length={v['length']}")
    if config.grid.mass or config.grid.size:
        cells = run_grid(config, out_dir, actor)
        for c in cells:
            print(f"mass_scale={c['mass_scale']:g} size_scale={c['size_scale']:g} "
                  f"success_rate={c['success_rate']:.4f}")
        print(f"success_rate={statistics.fmean(c['success_rate'] for c in cells):.4f}")
        return
    result = run_eval(config, out_dir, actor)
    print(f"mean_return={result['mean_return']:.2f}")
    print(f"success_rate={result['success_rate']:.4f}")


def main() -> None:
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name="eval", version_base="1.3")(_main)()


if __name__ == "__main__":
    main()
