# DDPG (Lillicrap et al. 2016), the paper's off-policy baseline (run with the shaped reward)
defaults:
  - /schema/algo/ddpg@_here_
  - _self_
name: ddpg
hidden_sizes: [400, 300]
actor_lr: 1.0e-4
critic_lr: 1.0e-3
gamma: 0.99
tau: 1.0e-3
batch_size: 64
buffer_size: 1000000
update_to_data: 1.0   # gradient steps per env step collected, made after each round of num_envs episodes
noise: ou             # ou | gaussian
noise_sigma: 0.2
ou_theta: 0.15
ou_dt: 0.01           # the OU process's time step (torchrl's, OpenAI baselines'); 1: one unit per env step
critic_l2: 1.0e-2
