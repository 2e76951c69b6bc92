"""dexrl-demos COMMAND key=value...: work with demonstration files.

  dexrl-demos replay task=door path=SOURCE [skip=0] [threads=0] [task.mass_scale=1] [task.size_scale=1]
      replay each demo's actions from its recorded initial state; print recorded
      return, replayed return and their ratio per demo, then the median ratio as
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

import os
import sys
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig

from ..config import GenerateConfig, ReplayConfig, fixed_scale, refuse_bad_values, seed_check, thread_checks
from ..demos import HDF5_SUFFIXES, check_replayable, expert_demos_file, load_demos, save_demos
from ..demos.generate import GenerateResult, GenerationFailed, generate
from ..demos.replay import replay_demos
from ..envs import check_scales
from ._hydra import CONF_DIR, friendly_errors, register_configs, typed_config


@friendly_errors("dexrl-demos replay")
def _replay(cfg) -> None:
    config: ReplayConfig = typed_config(cfg)
    refuse_bad_values([(config.skip >= 0, "skip", ">= 0 (leading steps left out of both returns)", config.skip),
                       *thread_checks(config)])
    check_scales(config.task.name, config.task.mass_scale, config.task.size_scale,
                 names=("task.mass_scale", "task.size_scale"))
    demos = load_demos(config.path, config.task.name)
    check_replayable(demos, config.path, config.task.name)
    shortest = min(len(d["actions"]) for d in demos)
    refuse_bad_values([(config.skip < shortest, "skip", f"below the shortest demo's length, {shortest}", config.skip)])
    result = replay_demos(config.task.name, demos, skip=config.skip, source=config.path, threads=config.threads,
                          mass_scale=config.task.mass_scale, size_scale=config.task.size_scale)
    print(f"{'demo':>4} {'recorded':>10} {'replayed':>10} {'ratio':>7} {'goal_steps':>10} {'success':>7}")
    for i, (rec, rep, ratio) in enumerate(zip(result.recorded, result.replayed, result.ratios)):
        print(f"{i:>4} {rec:>10.1f} {rep:>10.1f} {ratio:>7.4f} {result.goal_steps[i]:>10} {result.success[i]!s:>7}")
    print(f"median_ratio={result.median_ratio:.4f}")


def check_output_file(out: Path) -> None:
    """Refuse, before any rollout, an output path that could not be written as an HDF5 demo file."""
    if out.is_dir():
        raise ValueError(f"out={out} is a folder; expected a file name such as {out / 'demos.hdf5'}")
    if out.suffix.lower() not in HDF5_SUFFIXES:
        raise ValueError(f"out={out}: expected an HDF5 file name ending in {' or '.join(HDF5_SUFFIXES)}")
    folder = next(p for p in (out.absolute().parent, *out.absolute().parents) if p.exists())
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"out={out}: cannot write into {folder}")


def run_generate(config: GenerateConfig, run_dir: Path) -> tuple[Path, GenerateResult]:
    """Generate the demos and write them (to config.out, or run_dir/<task>-expert-v0.hdf5)."""
    refuse_bad_values([*thread_checks(config), seed_check(config.seed),
                       (config.max_attempts >= 0, "max_attempts", ">= 0 (0: 20 x episodes)", config.max_attempts)])
    task = config.task
    check_scales(task.name, task.mass_scale, task.size_scale, names=("task.mass_scale", "task.size_scale"))
    why = "demos are made at one fixed scaling, which a replay sets again (the files record no per-episode scale)"
    scales = {"mass_scale": fixed_scale("task.mass_scale", task.mass_scale, why),
              "size_scale": fixed_scale("task.size_scale", task.size_scale, why)}
    out = Path(config.out) if config.out else run_dir / expert_demos_file(task.name)
    check_output_file(out)
    torch.set_num_threads(config.torch_threads)
    try:
        result = generate(task.name, config.policy, config.episodes, config.noise, config.seed,
                          max_attempts=config.max_attempts or None, noise_units=config.noise_units,
                          threads=config.threads, **scales)
    except GenerationFailed as e:  # a user error: the wrong policy, or too much noise
        raise ValueError(str(e)) from None
    metadata = {"source": "dexrl-demos generate", "policy": str(config.policy), "noise": config.noise,
                "noise_units": config.noise_units, "seed": config.seed, "episodes_attempted": result.attempted,
                **scales}
    return save_demos(out, result.demos, config.task.name, metadata), result


@friendly_errors("dexrl-demos generate")
def _generate(cfg) -> None:
    config: GenerateConfig = typed_config(cfg)
    path, result = run_generate(config, Path(HydraConfig.get().runtime.output_dir))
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
