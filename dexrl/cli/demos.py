"""dexrl-demos COMMAND key=value...: work with demonstration files.

  dexrl-demos replay task=door path=PATH   replay each demo's actions from its
      recorded initial state; print recorded return, replayed return and their
      ratio per demo, then the median ratio as the last line.
"""

import sys

import hydra
from omegaconf import OmegaConf

from ..config import ReplayConfig, register_configs
from ..demos import load_demos
from ..demos.replay import replay_demos
from ._hydra import CONF_DIR, friendly_errors


@friendly_errors("dexrl-demos replay")
def _replay(cfg) -> None:
    config: ReplayConfig = OmegaConf.to_object(cfg)
    demos = load_demos(config.path, config.task)
    result = replay_demos(config.task, demos, skip=config.skip)
    print(f"{'demo':>4} {'recorded':>10} {'replayed':>10} {'ratio':>7}")
    for i, (rec, rep, ratio) in enumerate(zip(result.recorded, result.replayed, result.ratios)):
        print(f"{i:>4} {rec:>10.1f} {rep:>10.1f} {ratio:>7.4f}")
    print(f"median_ratio={result.median_ratio:.4f}")


COMMANDS = {"replay": (_replay, "demos_replay")}


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in COMMANDS:
        got = repr(sys.argv[1]) if len(sys.argv) > 1 else "nothing"
        print(f"dexrl-demos: error: expected a command ({', '.join(COMMANDS)}), got {got}\n{__doc__}", file=sys.stderr)
        sys.exit(2)
    fn, config_name = COMMANDS[sys.argv.pop(1)]
    register_configs()
    hydra.main(config_path=str(CONF_DIR), config_name=config_name, version_base="1.3")(fn)()


if __name__ == "__main__":
    main()
