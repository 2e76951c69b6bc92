# @package hydra
# dexrl -m hydra/launcher=parallel ...: the sweep's runs side by side on this machine (joblib, one
# process per run). Each run gets its share of the cores: cores // n_jobs threads (through
# DEXRL_THREADS, read by conf/config.yaml's `threads`) for MuJoCo and for torch's update, and one
# torch thread while sampling (torch_threads: 1).
defaults:
  - /hydra/launcher/joblib@launcher
launcher:
  n_jobs: -1  # runs at a time; -1: one per core
job:
  env_set:
    DEXRL_THREADS: ${dexrl.threads_per_job:${hydra.launcher.n_jobs}}
