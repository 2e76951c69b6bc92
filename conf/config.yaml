# dexrl: one run = task x algo x reward (+ demos), schema dexrl.config.ExperimentConfig
defaults:
  - experiment_schema
  - task: door
  - algo: dapg_tuned  # the released code's DAPG, narrower clone, larger step: the paper's N on door here (docs/results.md)
  - reward: shaped
  - demos: human
  - override hydra/help: dexrl
  - _self_

seed: 0
iterations: 100
trajectories_per_iter: 200  # the paper's N trajectories per iteration
num_envs: 0                 # simulations stepped together; 0: trajectories_per_iter
threads: ${oc.env:DEXRL_THREADS,0}  # MuJoCo threads, 0: all cores (sweep launchers set DEXRL_THREADS)
eval:
  every: 5
  episodes: 100             # the paper scores success on 100 trajectories
checkpoint_every: 5
resume: ${dexrl.sweeping:}     # a single run refuses a folder with checkpoints; a sweep (-m) resumes: finished runs are skipped
wandb: true

# run folders <task>-<algo>-<reward>[-<demos>demos]/seed<k>: -expertdemos etc. unless the demos are
# the paper's or the algorithm reads none
hydra:
  run:
    dir: outputs/runs/${dexrl.run_name:${task.name},${algo.name},${reward.type},${dexrl.demos_read:${algo},${demos.name}}}/seed${seed}
  sweep:
    dir: outputs/runs
    subdir: ${dexrl.run_name:${task.name},${algo.name},${reward.type},${dexrl.demos_read:${algo},${demos.name}}}/seed${seed}
  job:
    chdir: false
  callbacks:
    run_folder:  # refused before Hydra makes it, if it cannot be written
      _target_: dexrl.cli._hydra.RunFolderCheck
      prog: dexrl
  help:
    header: ${dexrl.help:dexrl.cli.train,algo,demos,reward,task,hydra/launcher}
