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

import statistics
from pathlib import Path

from . import refuse_unknown_renderer

refuse_unknown_renderer("dexrl-eval")  # before the imports below load MuJoCo

import hydra
from hydra.core.hydra_config import HydraConfig

from ..config import EvalConfig
from ..policy_eval import grid_requested, load_eval_policy, run_eval, run_grid, run_video
from ._hydra import CONF_DIR, friendly_errors, register_configs, typed_config


@friendly_errors("dexrl-eval")
def _main(cfg) -> None:
    config: EvalConfig = typed_config(cfg)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    policy = load_eval_policy(config)  # every check, and the policy file read once, before the video (if any) is filmed
    if config.video:
        for v in run_video(config, out_dir, policy):
            print(f"video={v['path']} success={v['success']} length={v['length']}")
    if grid_requested(config):
        cells = run_grid(config, out_dir, policy)
        for c in cells:
            print(f"mass_scale={c['mass_scale']:g} size_scale={c['size_scale']:g} "
                  f"success_rate={c['success_rate']:.4f}")
        print(f"success_rate={statistics.fmean(c['success_rate'] for c in cells):.4f}")
        return
    result = run_eval(config, out_dir, policy)
    print(f"mean_return={result['mean_return']:.2f}")
    print(f"success_rate={result['success_rate']:.4f}")


def main() -> None:
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name="eval", version_base="1.3")(_main)()


if __name__ == "__main__":
    main()
