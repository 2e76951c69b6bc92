# DAPG (paper VI-B): BC pretraining, then NPG on the augmented gradient of eq. 6
defaults:
  - /schema/algo/policy_gradient@_here_
  - _self_
name: dapg
bc_epochs: 5
lam0: 0.1
lam1: 0.95
weighting: paper   # paper: lam0 lam1^k max A; constant: the released code (use lam0=0.01)
step_size: 0.05
