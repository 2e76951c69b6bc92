# dexrl-eval: success rate of a policy's mean action (schema: dexrl.config.EvalConfig)
defaults:
  - eval_schema
  - _self_

task: door
policy: ???
episodes: 100
seed: 0

hydra:
  run:
    dir: outputs/eval/${task}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
