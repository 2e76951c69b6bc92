# dexrl-demos generate: expert demos with uniform action noise, written as dexrl's HDF5 demo file (Minari's layout)
# (schema: dexrl.config.GenerateConfig)
defaults:
  - generate_schema
  - task: hammer
  - override hydra/help: dexrl
  - _self_

policy: ???
episodes: 25
noise: 0.1
seed: 0
out: ""

hydra:
  run:
    dir: outputs/demos/generate/${task.name}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  callbacks:
    run_folder:  # refused before Hydra makes it, if it cannot be written
      _target_: dexrl.cli._hydra.RunFolderCheck
      prog: dexrl-demos
  help:
    header: ${dexrl.help:dexrl.cli.demos,task}
