# dexrl-demos replay: replay recorded demos in the env (schema: dexrl.config.ReplayConfig)
defaults:
  - replay_schema
  - task: door
  - override hydra/help: dexrl
  - _self_

path: ???
skip: 0

hydra:
  run:
    dir: outputs/demos/replay/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  callbacks:
    run_folder:  # refused before Hydra makes it, if it cannot be written
      _target_: dexrl.cli._hydra.RunFolderCheck
      prog: dexrl-demos
  help:
    header: ${dexrl.help:dexrl.cli.demos,task}
