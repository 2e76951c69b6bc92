"""dexrl-demos COMMAND key=value...: work with demonstration files.

  dexrl-demos replay task=door path=SOURCE [skip=0] [threads=0] [task.mass_scale=1] [task.size_scale=1]
      replay each demo's actions from its recorded initial state; print recorded
      return, replayed return and their ratio per demo, its goal steps and success
      (over the whole demo, and in_<horizon>: within an episode's steps), then the median ratio as
      the last line (skip: leading steps left out of both returns; the scales: the
      object's, as in training). SOURCE: a
      hand_dapg pickle, a dexrl or Minari HDF5 file, or a Minari dataset id
      (D4RL/door/human-v2, looked up in $DEXRL_DATA_DIR, $MINARI_DATASETS_PATH,
      ~/.minari/datasets).
  dexrl-demos generate task=hammer policy=PATH episodes=25 noise=0.1 seed=0 [noise_units=action] [out=FILE]
      [threads=0]
      record successful episodes of the policy's mean action plus uniform action
      noise U[-noise, noise] (in each actuator's units, rad or m, as the paper; or
      noise_units=action: in the normalized action's) in dexrl's HDF5 demo file,
      Minari's layout (default: in the run folder outputs/demos/generate/...,
      <task>-expert-v0.hdf5); print the kept episodes' mean return and success,
      then path=FILE as the last line.
  threads: MuJoCo threads (0: all cores).
"""

import sys
from pathlib import Path

from . import refuse_unknown_renderer

refuse_unknown_renderer("dexrl-demos")  # before the imports below load MuJoCo

import hydra
from hydra.core.hydra_config import HydraConfig

from ..config import GenerateConfig, ReplayConfig, refuse_bad_values, thread_checks
from ..demos import load_demos
from ..demos.generate import generate_file
from ..demos.replay import replay_demos
from ..envs import TASKS
from ._hydra import CONF_DIR, friendly_errors, register_configs, typed_config


@friendly_errors("dexrl-demos replay")
def _replay(cfg) -> None:
    config: ReplayConfig = typed_config(cfg)
    refuse_bad_values([(config.skip >= 0, "skip", ">= 0 (leading steps left out of both returns)", config.skip),
                       *thread_checks(config)])
    config.task.check()
    demos = load_demos(config.path, config.task.name, config.task.mass_scale, config.task.size_scale)
    result = replay_demos(config.task.name, demos, skip=config.skip, source=config.path, threads=config.threads,
                          mass_scale=config.task.mass_scale, size_scale=config.task.size_scale)
    horizon = f"in_{TASKS[config.task.name].horizon}"  # success within the episode an env would have run
    print(f"{'demo':>4} {'recorded':>10} {'replayed':>10} {'ratio':>7} {'goal_steps':>10} {'success':>7} {horizon:>7}")
    for i, (rec, rep, ratio) in enumerate(zip(result.recorded, result.replayed, result.ratios)):
        print(f"{i:>4} {rec:>10.1f} {rep:>10.1f} {ratio:>7.4f} {result.goal_steps[i]:>10} {result.success[i]!s:>7} "
              f"{result.horizon_success[i]!s:>7}")
    print(f"median_ratio={result.median_ratio:.4f}")


@friendly_errors("dexrl-demos generate")
def _generate(cfg) -> None:
    config: GenerateConfig = typed_config(cfg)
    path, result = generate_file(config, Path(HydraConfig.get().runtime.output_dir))
    kept = len(result.demos)
    print(f"kept {kept} successful episodes of {result.attempted} rolled out "
          f"({kept / result.attempted:.1%} success; noise {config.noise} in {config.noise_units} units, seed {config.seed})")
    print(f"mean_return={result.returns.mean():.2f}")  # of the kept episodes
    print("success_rate=1.0000")  # of the kept episodes: only successes are kept
    print(f"path={path.resolve()}")


COMMANDS = {"replay": (_replay, "demos_replay"), "generate": (_generate, "demos_generate")}


def main() -> None:
    if len(sys.argv) == 2 and sys.argv[1] in ("-h", "--help"):
        print(__doc__)
        return
    if len(sys.argv) < 2 or sys.argv[1] not in COMMANDS:
        got = repr(sys.argv[1]) if len(sys.argv) > 1 else "nothing"
        print(f"dexrl-demos: error: expected a command ({', '.join(COMMANDS)}), got {got}\n{__doc__}", file=sys.stderr)
        sys.exit(2)
    fn, config_name = COMMANDS[sys.argv.pop(1)]
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")(fn)()


if __name__ == "__main__":
    main()
