# @package hydra
# dexrl -m hydra/launcher=local ...: the submitit launcher with its local executor: each run a
# separate process on this machine, all at once, logs in <sweep dir>/.submitit. Tries a cluster
# sweep here before submitting it with hydra/launcher=slurm.
defaults:
  - /hydra/launcher/submitit_local@launcher
launcher:
  timeout_min: 720
  cpus_per_task: 1
  nodes: 1
  tasks_per_node: 1
  submitit_folder: ${hydra.sweep.dir}/.submitit/%j
job:
  env_set:
    DEXRL_THREADS: ${hydra.launcher.cpus_per_task}
