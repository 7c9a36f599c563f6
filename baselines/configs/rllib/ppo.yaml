# Multi-agent PPO with RLlib (python -m baselines.train --framework rllib) on the PettingZoo
# ParallelEnv: every robot is an agent. policies: shared = one module every robot uses
# (parameter sharing, like the SB3 configs); per_robot = one module per robot.
# timesteps count robot-steps, as the SB3 configs (one env step of an m-robot scenario is
# m timesteps). Numbers in YAML need a dot before an exponent (3.0e-4, not 3e-4).
version: 1
framework: rllib
algo: ppo
scenario: triangle
env: {}
timesteps: 3000000
seed: 0
torch_threads: 1
num_env_runners: 2          # sampling processes (0: sample in the learner's process)
num_envs_per_env_runner: 32   # sub-envs per runner, stepped as one vector (RLlib's sync vector env)
policies: shared            # shared | per_robot
# Rewards are multiplied by this while training (RLlib has no reward normalisation like
# SB3's VecNormalize; per-robot returns are in the hundreds). Curves and TensorBoard
# report unscaled returns; evaluation uses the environment's own rewards.
reward_scale: 0.1
# Observations pass RLlib's MeanStdFilter connector (running mean/std per robot, clipped to
# +-10, like SB3's VecNormalize); without it the return hardly moved in 0.75 M robot-steps
# (docs/scale.md). The final statistics are saved as model/observation_filter.npz.
obs_filter: true
hyperparams:                # keywords of ray.rllib PPOConfig.training
  train_batch_size_per_learner: 4096   # env steps per iteration (x m robot-steps)
  minibatch_size: 1024                 # module steps (robot-steps) per SGD minibatch
  num_epochs: 10
  lr: 3.0e-4
  gamma: 0.99
  lambda_: 0.95
  clip_param: 0.2
  vf_clip_param: 100.0
  vf_loss_coeff: 0.5
  entropy_coeff: 0.0
  use_kl_loss: false
  grad_clip: 0.5
  grad_clip_by: global_norm
model:                      # fields of ray.rllib DefaultModelConfig
  fcnet_hiddens: [64, 64]
  fcnet_activation: tanh
  vf_share_layers: false
checkpoint: {every: 500000, keep: 3}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
