# dexrl-eval: success rate of a policy's mean action (schema: dexrl.config.EvalConfig)
defaults:
  - eval_schema
  - task: door
  - reward: shaped
  - _self_

policy: ???
episodes: 100
seed: 0

hydra:
  run:
    dir: outputs/eval/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  help:  # the command's usage and the groups it reads (Hydra's default lists every group in conf/)
    template: |-
      ${dexrl.usage:dexrl.cli.eval}
      == Configuration groups ==
      Compose your configuration from those groups (group=option)

      ${dexrl.group_options:task,reward}

      == Config ==
      Override anything in the config (foo.bar=value)

      $CONFIG
      ${hydra.help.footer}
