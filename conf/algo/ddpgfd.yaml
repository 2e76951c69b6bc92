# DDPGfD (Vecerik et al. 2017) as the DAPG paper summarises it (run with the sparse reward and demos):
# (1) demos kept in the replay buffer, (2) prioritized replay with a demo bonus, (3) n-step returns
# mixed with 1-step ones, (4) L2 on actor and critic. The values of (2)-(4) are ours: neither paper gives them.
defaults:
  - ddpg
  - _self_
name: ddpgfd
demos_in_buffer: true
prioritized: true
per_alpha: 0.6
per_beta: 0.4
per_eps: 1.0e-6
demo_bonus: 1.0
per_weights: normalised  # importance weights as torchrl's sum(w * loss) / sum(w); mean: mean(w * loss) (Schaul et al.)
n_step: 10
nstep_weight: 1.0
actor_l2: 1.0e-4
critic_l2: 1.0e-2
pretrain_steps: 0     # optional: gradient steps on the demos alone before interaction
