# @package hydra
# dexrl -m hydra/launcher=slurm ...: one SLURM job per run (submitit), the same sweep as on one machine.
# Set the cluster's partition/account: hydra.launcher.partition=... hydra.launcher.account=...
# A run that hits the time limit is requeued and continues from its checkpoint (a sweep job resumes by default):
# warned by SIGUSR2 signal_delay_s before the limit, it checkpoints the iteration in progress first (up to 90 s).
defaults:
  - /hydra/launcher/submitit_slurm@launcher
launcher:
  timeout_min: 720  # per run; DAPG on door takes about 7 s per iteration on 2 cores
  cpus_per_task: 4
  mem_gb: 8
  nodes: 1
  tasks_per_node: 1
  max_num_timeout: 3  # requeues after a timeout
  array_parallelism: 64  # runs at a time
  submitit_folder: ${hydra.sweep.dir}/.submitit/%j
job:
  env_set:
    DEXRL_THREADS: ${hydra.launcher.cpus_per_task}  # MuJoCo threads per run: its CPUs
