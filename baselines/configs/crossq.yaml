# CrossQ (sb3-contrib): SAC without target networks, batch-renormalised critics.
version: 1
algo: crossq
scenario: triangle
env: {}
n_envs: 8
timesteps: 1000000
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  learning_rate: 1.0e-3
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
  ent_coef: auto
  policy_kwargs:          # CrossQ's default critic is 1024 wide; 512 keeps CPU updates fast
    net_arch: {pi: [256, 256], qf: [512, 512]}
checkpoint: {every: 200000, keep: 3, replay_buffer: false}
log: {every: 10000}
eval: {episodes: 20, seed: 1000}
