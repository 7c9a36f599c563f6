# PPO with CAPS (baselines/caps_ppo.py): PPO plus a penalty on how far the policy's
# deterministic action moves between a robot's consecutive observations (caps_temporal) and
# between an observation and a perturbed copy of it (caps_spatial), added to PPO's loss. It
# is there to test whether pricing the steepness of the action map stops the steering
# chatter of fast PPO settings, which the reward's smoothness term prices only weakly.
# These are the settings of the probe results/probes/tobs_j50e3klT002_s0 (ppo.yaml with 128
# copies, 64-step rollouts, 3 epochs, target_kl 0.02 and the temporal term at 0.02; it ran
# with --set obstacle_jitter=0.5 --max-minutes 15 on triangle_obstacle, seed 0; see
# results/probes/README.md, "the fast settings around the obstacle"): 47.7 M robot-steps in
# 15 minutes, no obstacle contact on either split, 4.3x the expert's control effort, but
# 5.8x its train-split tail error. Seeds 1 and 2 from this file (tobs_caps_yaml_s*) never
# learned to finish an episode within 15 minutes: 1 seed of 3. Measured on that scenario
# only; not tuned. At the other weightings tried (0.01-1.0, with or without the spatial term and
# target_kl) it learned more slowly than the same PPO without CAPS. The extra actor passes
# cost 40-50 % of the sampling rate. Use it with --algo ppo_caps.
version: 1
algo: ppo_caps
scenario: triangle
# Starts drawn as widely as the test split's (any heading, +-0.25 m): a policy that has only
# seen the nominal starts (+-0.1 rad) does not finish from a robot facing backwards. The
# test split still holds out its perturbed paths, the sensor/actuation noise and the drift.
env: {init_heading_noise: 3.141592653589793, init_position_noise: 0.25}
n_envs: 128              # scenario copies per batch (ppo.yaml: 16)
timesteps: 45000000      # robot-steps (~15 minutes on one core); --max-minutes alone lifts it
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:
  n_steps: 64             # per VecEnv row: a rollout is n_steps * n_envs * m transitions
  batch_size: 1024
  n_epochs: 3             # at most: target_kl can stop an update sooner
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: 0.02
  # CAPS: lambda_T, lambda_S (per unit of normalised action) and sigma_S (normalised
  # observation units); see baselines/caps_ppo.py
  caps_temporal: 0.02
  caps_spatial: 0.0
  caps_sigma: 0.05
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
