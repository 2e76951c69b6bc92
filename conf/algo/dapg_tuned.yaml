# The released code's DAPG (constant demo weight lam0 lam1^k, lam0 = 0.01) with a narrower clone and a
# larger step, the setting that meets the paper's N <= 42 on door seeds 0-2 here (38, 28, 38; shaped
# reward, human demos; docs/results.md). BC is the paper's maximum likelihood, 30 epochs: sampled-action
# spread 0.10 instead of the MSE clone's 0.29. A step of KL delta/2 moves the policy's mean in proportion
# to sigma * sqrt(delta), so the narrower clone takes a larger delta (0.5, against dapg_released's 0.2).
# Tuned on door only.
defaults:
  - /schema/algo/policy_gradient@_here_
  - _self_
name: dapg_tuned
bc_epochs: 30
bc_loss: nll
lam0: 0.01
lam1: 0.95
weighting: constant
step_size: 0.5
