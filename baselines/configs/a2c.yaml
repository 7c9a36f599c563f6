# A2C (stable-baselines3), shared policy over every robot.
version: 1
algo: a2c
scenario: triangle
env: {}
n_envs: 16
timesteps: 3000000
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  n_steps: 16
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  use_rms_prop: true
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -0.5
checkpoint: {every: 500000, keep: 3, replay_buffer: false}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
