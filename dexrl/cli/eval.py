"""dexrl-eval task=door policy=PATH episodes=100: success of a policy's mean action.

Accepts a dexrl policy file or run checkpoint, or a released mjrl pickle. Ends
its output with ``success_rate=<fraction>``; writes the per-episode results to
episodes.json in its run folder.
"""

import json
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from ..config import EvalConfig
from ..envs import TASKS, check_task, make_env
from ..evaluation import evaluate
from ..policies import load_policy, make_actor
from ._hydra import CONF_DIR, friendly_errors, register_configs


def run_eval(cfg: EvalConfig, out_dir: Path) -> dict:
    torch.set_num_threads(cfg.torch_threads)
    if cfg.episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {cfg.episodes}")
    task = TASKS[check_task(cfg.task.name)]
    net = load_policy(cfg.policy, task.obs_dim, task.act_dim)
    num_envs = cfg.num_envs or min(cfg.episodes, 100)
    env = make_env(cfg.task.name, num_envs=num_envs, reward=cfg.reward, seed=cfg.seed, threads=cfg.threads,
                   mass_scale=cfg.task.mass_scale, size_scale=cfg.task.size_scale)
    stats = evaluate(env, make_actor(net), cfg.episodes, stochastic=cfg.stochastic)
    result = {"task": cfg.task.name, "mass_scale": cfg.task.mass_scale, "size_scale": cfg.task.size_scale,
              "policy": str(cfg.policy), "episodes": cfg.episodes, "seed": cfg.seed,
              "success_rate": stats.success_rate, "mean_return": stats.mean_return,
              "per_episode": stats.as_records()}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "episodes.json").write_text(json.dumps(result, indent=1))
    return result


@friendly_errors("dexrl-eval")
def _main(cfg) -> None:
    config: EvalConfig = OmegaConf.to_object(cfg)
    result = run_eval(config, Path(HydraConfig.get().runtime.output_dir))
    print(f"mean_return={result['mean_return']:.2f}")
    print(f"success_rate={result['success_rate']:.4f}")


def main() -> None:
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name="eval", version_base="1.3")(_main)()


if __name__ == "__main__":
    main()
