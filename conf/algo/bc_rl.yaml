# "BC + RL": NPG after BC pretraining, no demo term (lam0 = 0)
defaults:
  - /schema/algo/policy_gradient@_here_
  - _self_
name: bc_rl
bc_epochs: 5
lam0: 0.0
step_size: 0.05
