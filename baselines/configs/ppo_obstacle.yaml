# PPO on triangle_obstacle with the obstacle moved about (env_variants): ppo.yaml's
# hyperparameters, the default reward, no expert data. For triangle_obstacle only (its
# variants put one obstacle of radius 0.2 m at 9 places; on another scenario they would add
# an obstacle to its task).
#
# Why: in triangle_obstacle the obstacle always sits at (1, 0), on the path, so a policy
# trained there can learn where to swerve from its progress along the path instead of from
# the obstacle slots it observes, and the test split (path turned by 0.1 rad: the obstacle
# 0.2 m to the right of the path) then finds it driving into the obstacle. Here each episode
# has the obstacle at x in {0.8, 1.0, 1.2} m and y in {-0.25, 0, 0.25} m (2 copies each, 18
# scenario copies, 54 robot rows per step). The test split's other held-out conditions
# (turned path, noise, drift) stay out of training; its obstacle position relative to the path
# lies inside the trained range (see results/README.md).
version: 1
algo: ppo
scenario: triangle_obstacle
# Starts drawn as widely as the test split's (any heading, +-0.25 m): a policy that has only
# seen the nominal starts (+-0.1 rad) does not finish from a robot facing backwards. The
# test split still holds out its perturbed paths, the sensor/actuation noise and the drift.
env: {init_heading_noise: 3.141592653589793, init_position_noise: 0.25}
n_envs: 2                 # copies of each variant: 18 scenario copies in all
env_variants:
  - {obstacles: [[0.8, -0.25, 0.2]]}
  - {obstacles: [[0.8, 0.0, 0.2]]}
  - {obstacles: [[0.8, 0.25, 0.2]]}
  - {obstacles: [[1.0, -0.25, 0.2]]}
  - {obstacles: [[1.0, 0.0, 0.2]]}
  - {obstacles: [[1.0, 0.25, 0.2]]}
  - {obstacles: [[1.2, -0.25, 0.2]]}
  - {obstacles: [[1.2, 0.0, 0.2]]}
  - {obstacles: [[1.2, 0.25, 0.2]]}
timesteps: 8000000       # robot-steps (~8-10 minutes on one core); --max-minutes alone lifts it
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  n_steps: 256            # per VecEnv row: a rollout is n_steps * n_envs * m transitions
  batch_size: 1024
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  # gSDE exploration with tanh-squashed actions: without it (a Gaussian whose mean is only
  # clipped to the box) 4 of 6 runs from scratch converged to bang-bang control, 11-19x the
  # expert's control effort (results/*/ppo_plain_s*); with it the mean action is bounded
  # (on triangle 1 of 3 runs within every bound, effort 1.8-6.6x; see results/README.md).
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -2.0
    squash_output: true
    ortho_init: false
checkpoint: {every: 500000, keep: 3, replay_buffer: false}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
