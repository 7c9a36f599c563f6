version: 1
algo: ppo
scenario: triangle
env: {}
n_envs: 16
timesteps: 30000000
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
      pi: [64, 64]
      vf: [64, 64]
    activation_fn: tanh
    log_std_init: -0.5
checkpoint: {every: 500000, keep: 3, replay_buffer: false}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
bc:
  dataset: {episodes: 64, seed: 100000, action_noise: 0.1, batch_size: 64}
  training: {epochs: 30, batch_size: 512, learning_rate: 0.001, ent_weight: 0.001,
    vf_coef: 0.5, holdout: 0.1, var_floor: 0.0001, gamma: 0.99}
  dagger: {rounds: 3, episodes: 16, epochs: 10}
  finetune: {log_std: -1.0}
