# dexrl-eval: success rate of a policy's mean action (schema: dexrl.config.EvalConfig)
defaults:
  - eval_schema
  - task: door
  - reward: shaped
  - override hydra/help: dexrl
  - _self_

policy: ???
episodes: 100
seed: 0

hydra:
  run:
    dir: outputs/eval/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  callbacks:
    run_folder:  # refused before Hydra makes it, if it cannot be written
      _target_: dexrl.cli._hydra.RunFolderCheck
      prog: dexrl-eval
  help:
    header: ${dexrl.help:dexrl.cli.eval,task,reward}
