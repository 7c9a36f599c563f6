# SAC, shared policy over every robot. Each env step adds n_envs * m transitions to the
# replay buffer; gradient_steps per env step sets the update-to-data ratio.
version: 1
algo: sac
scenario: triangle
env: {}
n_envs: 8
timesteps: 1000000
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  learning_rate: 3.0e-4
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]
checkpoint: {every: 200000, keep: 3, replay_buffer: false}
log: {every: 10000}
eval: {episodes: 20, seed: 1000}
