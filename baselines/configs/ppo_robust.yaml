# PPO for direct control that holds on the test split: baselines/configs/ppo.yaml with
#   - the test split's sensor and actuation noise in training (the same sigmas; the test
#     split's perturbed paths, drift and episodes stay held out): the policies trained
#     without it lost their test-split tracking to the noise (results/README.md);
#   - the learning rate annealed linearly to 0 over `timesteps` (40 M robot-steps);
#   - target_kl: an update stops its epochs once the policy has moved by 1.5 x 0.02 in KL.
#     Without it one of three seeds collapsed at 7 M robot-steps (results/triangle/
#     ppo_noiselin_s1);
#   - 128 scenario copies with 64-step rollouts (24,576 robot-steps per update) and 3 epochs
#     over 1024-sample minibatches: each step batches 8x ppo.yaml's robots through the
#     policy, and each sample is reused at most 3 times (ppo.yaml: 10). That samples at
#     77-84 k robot-steps/s on one core, 4.8x the v1 runs' code run beside it; with 64
#     copies and 10 epochs (the ppo_robust_e10 rows) it was 33-36 k/s, with the same
#     quality on every seed (results/README.md, "128 copies and at most 3 epochs").
# Rows trained with it: results/triangle/ppo_robust_s* (results/README.md).
# Use it with --config baselines/configs/ppo_robust.yaml. What it is for: measured on
# triangle (3 seeds); its 10-epoch predecessor also on line_sine (1 seed), both without
# obstacles; with 8 robots (octagon_circle) that one learned nothing in 10 M robot-steps.
# Around an obstacle (triangle_obstacle) that one learned nothing within 15 minutes, and
# this file's copies and epochs on ppo.yaml there controlled bang-bang
# (results/probes/README.md): use ppo.yaml there. With the returns left unscaled
# (-o vecnormalize.norm_reward=false) and --set obstacle_jitter=0.5 this file learns there on
# every seed within 15 minutes, but no seed met every bound of issue 18's item 2 (results/
# probes/README.md, fourth session of 2026-12-25). On procedural its +-0.25 m starts are
# refused before training, as ppo.yaml's are.
# The schedule decays over `timesteps`: --max-minutes does not lift it here (it does for
# a constant learning rate), so a wall-time budget stops the run early at the most.
version: 1
algo: ppo
scenario: triangle
# Starts drawn as widely as the test split's (any heading, +-0.25 m): a policy that has only
# seen the nominal starts (+-0.1 rad) does not finish from a robot facing backwards. The
# noise is the test split's (formation_envs.config.TEST_CONDITIONS); the test split still
# holds out its perturbed paths and the drift.
env:
  init_heading_noise: 3.141592653589793
  init_position_noise: 0.25
  noise: {position: 0.01, heading: 0.02, speed: 0.02, turn_rate: 0.05}
n_envs: 128              # scenario copies per batch (ppo.yaml: 16)
timesteps: 40000000      # robot-steps (~8 minutes on one core); the schedule ends here
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  n_steps: 64             # per VecEnv row: a rollout is n_steps * n_envs * m transitions
  batch_size: 1024
  n_epochs: 3             # at most: target_kl can stop an update sooner
  learning_rate: linear:3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.02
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
