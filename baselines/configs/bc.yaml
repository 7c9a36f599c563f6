# Behaviour cloning of the expert (Algorithm III.1) into a PPO-compatible policy.
# `--algo bc` trains only this; `--algo ppo --init-from-expert` uses the `bc` section below
# (with PPO's own policy architecture and gamma) and then fine-tunes with PPO.
version: 1
algo: bc
scenario: triangle
env: {}
n_envs: 1
timesteps: 0              # no RL
seed: 0
torch_threads: 1
vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
hyperparams:              # PPO constructor arguments of the saved model (its policy)
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -0.5
bc:
  dataset:
    episodes: 64          # expert episodes, seeds seed .. seed + episodes - 1
    seed: 100000          # far from the evaluation seeds
    action_noise: 0.1     # std of Gaussian noise on executed actions (labels stay clean)
    batch_size: 64        # episodes simulated together
  training:
    epochs: 30
    batch_size: 512
    learning_rate: 1.0e-3
    ent_weight: 1.0e-3    # entropy bonus in the negative log-likelihood objective
    vf_coef: 0.5          # weight of the critic's regression on returns-to-go
    holdout: 0.1          # fraction of rows held out for the reported holdout losses
    var_floor: 1.0e-4     # floor of the observation variance in the VecNormalize statistics
    gamma: 0.99           # discount of the returns-to-go (PPO's gamma when fine-tuning)
  dagger:
    rounds: 3             # DAgger rounds after cloning (--dagger N); on triangle_obstacle
                          # plain cloning grazes the obstacle in some episodes, 3 rounds fix it
    episodes: 16          # learner episodes labelled per round
    epochs: 10
  finetune:
    log_std: -1.0         # Gaussian log std set before PPO fine-tuning (null: keep)
checkpoint: {every: 100000, keep: 3, replay_buffer: false}
log: {every: 20000}
eval: {episodes: 20, seed: 1000}
