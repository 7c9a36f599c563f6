version: 1
framework: sb3
algo: sac
scenario: triangle_obstacle
env: {init_heading_noise: 3.141592653589793, init_position_noise: 0.25}
timesteps: 100000000
seed: 0
torch_threads: 1
hyperparams:
  learning_rate: 0.0003
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
checkpoint: {every: 200000, keep: 3, replay_buffer: false}
log: {every: 10000}
eval: {episodes: 20, seed: 1000}
n_envs: 16
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
bc: {}
team_sizes: []
env_variants: []
