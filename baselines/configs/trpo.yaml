# TRPO (sb3-contrib), shared policy over every robot.
version: 1
algo: trpo
scenario: triangle
env: {}
n_envs: 16
timesteps: 3000000
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  n_steps: 256
  batch_size: 1024
  learning_rate: 1.0e-3     # of the value function
  gamma: 0.99
  gae_lambda: 0.95
  target_kl: 0.01
  n_critic_updates: 10
  cg_max_steps: 15
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -0.5
checkpoint: {every: 500000, keep: 3, replay_buffer: false}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
