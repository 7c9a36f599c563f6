# PPO with CAPS (baselines/caps_ppo.py): ppo.yaml's settings, plus a penalty on how far the
# policy's deterministic action moves between a robot's consecutive observations
# (caps_temporal) and between an observation and a perturbed copy of it (caps_spatial),
# added to PPO's loss. It is there to test whether pricing the steepness of the action map
# stops bang-bang steering, which the reward's smoothness term prices only weakly.
# Measured so far only on triangle_obstacle (seed 0, obstacle_jitter=0.5, 128 copies with
# 64-step rollouts and 3 epochs, 15 minutes; results/probes/README.md, "CAPS"): at every
# weighting tried (0.01-1.0) it learned more slowly than the same PPO without it, at equal
# samples and at equal wall time, and no run met item 2 of issue 18. The weights below are
# the probe that came nearest (temporal term alone, 0.05): it finished every train-split
# episode, at 3.9x the expert's control effort where the PPO without it had 10.3x, but with
# 8.1x its tail error. The extra actor passes cost about 40-50 % of the sampling rate.
# Use it with --algo ppo_caps (or --config baselines/configs/ppo_caps.yaml); not tuned.
version: 1
algo: ppo_caps
scenario: triangle
# Starts drawn as widely as the test split's (any heading, +-0.25 m): a policy that has only
# seen the nominal starts (+-0.1 rad) does not finish from a robot facing backwards. The
# test split still holds out its perturbed paths, the sensor/actuation noise and the drift.
env: {init_heading_noise: 3.141592653589793, init_position_noise: 0.25}
n_envs: 16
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
  # CAPS: lambda_T, lambda_S (per unit of normalised action) and sigma_S (normalised
  # observation units); see baselines/caps_ppo.py
  caps_temporal: 0.05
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
