version: 1
framework: sb3
algo: ppo
scenario: triangle_obstacle
env:
  init_heading_noise: 3.141592653589793
  init_position_noise: 0.25
  noise: {position: 0.01, heading: 0.02, speed: 0.02, turn_rate: 0.05}
  obstacle_jitter: 0.5
timesteps: 35000000
seed: 2
torch_threads: 1
hyperparams:
  n_steps: 64
  batch_size: 1024
  n_epochs: 3
  learning_rate: linear:3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.02
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs:
    net_arch:
      pi: [128, 128]
      vf: [128, 128]
    activation_fn: tanh
    log_std_init: -2.0
    squash_output: true
    ortho_init: false
checkpoint: {every: 500000, keep: 3, replay_buffer: false}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
n_envs: 128
vecnormalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0, clip_reward: 10.0}
bc: {}
team_sizes: []
env_variants: []
