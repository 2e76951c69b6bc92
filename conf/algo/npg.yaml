# NPG from scratch (paper eqs. 2-4)
defaults:
  - /schema/algo/policy_gradient@_here_
  - _self_
name: npg
bc_epochs: 0
lam0: 0.0
step_size: 0.05
