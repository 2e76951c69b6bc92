# DAPG as the released hand_dapg/mjrl code runs it (docs/algorithms.md): constant demo weight
# lam0 lam1^k with lam0 = 0.01, BC by MSE on the mean with log-std set from the demo actions.
# The normalized step is 0.2, not the released config's 0.05: the step that gets door's median N
# over seeds 0-2 to the paper's 42 here (44 over eight seeds; 0.1: 69; docs/results.md). The step rule is the same eq. 4 as the paper's.
defaults:
  - /schema/algo/policy_gradient@_here_
  - _self_
name: dapg_released
bc_epochs: 5
bc_loss: mse
lam0: 0.01
lam1: 0.95
weighting: constant
step_size: 0.2
