# behaviour cloning alone (paper eq. 5), evaluated with the mean policy
defaults:
  - /schema/algo/policy_gradient@_here_
  - _self_
name: bc
rl: false
bc_epochs: 5
lam0: 0.0
