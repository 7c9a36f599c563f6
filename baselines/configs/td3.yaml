# TD3, shared policy over every robot; exploration noise drawn independently per robot row.
version: 1
algo: td3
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
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  policy_delay: 2
  action_noise: {type: normal, sigma: 0.1}
  policy_kwargs:
    net_arch: [256, 256]
checkpoint: {every: 200000, keep: 3, replay_buffer: false}
log: {every: 10000}
eval: {episodes: 20, seed: 1000}
