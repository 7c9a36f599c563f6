version: 1
framework: rllib
algo: ppo
scenario: triangle
env: {}
timesteps: 1000000000000
seed: 0
torch_threads: 1
hyperparams: {train_batch_size_per_learner: 4096, minibatch_size: 1024, num_epochs: 10,
  lr: 0.0003, gamma: 0.99, lambda_: 0.95, clip_param: 0.2, vf_clip_param: 100.0, vf_loss_coeff: 0.5,
  entropy_coeff: 0.0, use_kl_loss: false, grad_clip: 0.5, grad_clip_by: global_norm}
checkpoint: {every: 500000, keep: 3}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
num_env_runners: 2
num_envs_per_env_runner: 32
policies: shared
reward_scale: 0.1
model:
  fcnet_hiddens: [64, 64]
  fcnet_activation: tanh
  vf_share_layers: false
obs_filter: true
