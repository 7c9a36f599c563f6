"""Single-agent PPO with Tianshou 2.x on the joint Gymnasium env ``FormationEnvs/<Scenario>-v1``.

The Gymnasium view is centralised: one policy sees every robot's observation and
commands every robot (action ``(2 m,)`` in [-1, 1]). Tianshou pulls numba, pandas and
h5py and pins ``filelock<4`` through ``virtualenv``, so it goes into its own virtual
environment (see docs/clients.md)::

    python -m venv .venv-tianshou && . .venv-tianshou/bin/activate
    pip install torch==2.13.0              # the CPU wheel where the index serves one
    pip install -c <(echo torch==2.13.0) -e . tianshou
    python examples/tianshou_ppo.py --scenario Triangle --epochs 2
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch
from tianshou.algorithm import PPO
from tianshou.algorithm.modelfree.reinforce import ProbabilisticActorPolicy
from tianshou.algorithm.optim import AdamOptimizerFactory
from tianshou.data import Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv
from tianshou.trainer import OnPolicyTrainerParams
from tianshou.utils.net.common import Net
from tianshou.utils.net.continuous import ContinuousActorProbabilistic, ContinuousCritic
from torch.distributions import Independent, Normal

import formation_envs  # noqa: F401  (registers the FormationEnvs/* ids)


def train(scenario: str = "Triangle", epochs: int = 2, steps_per_epoch: int = 1000, n_envs: int = 2,
          max_cycles: int = 100, seed: int = 0):
    """Train PPO for ``epochs`` epochs; returns ``(algorithm, info stats, test env)``."""
    env_id = f"FormationEnvs/{scenario}-v1"
    env = gym.make(env_id, max_cycles=max_cycles)
    train_envs = DummyVectorEnv([lambda: gym.make(env_id, max_cycles=max_cycles)] * n_envs)
    test_envs = DummyVectorEnv([lambda: gym.make(env_id, max_cycles=max_cycles)] * 2)
    np.random.seed(seed)  # noqa: NPY002  (Tianshou draws minibatches from the global generator)
    torch.manual_seed(seed)
    train_envs.seed(seed)
    test_envs.seed(seed + 1000)

    obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
    actor = ContinuousActorProbabilistic(
        preprocess_net=Net(state_shape=obs_shape, hidden_sizes=(64, 64), activation=torch.nn.Tanh),
        action_shape=act_shape, unbounded=True)
    critic = ContinuousCritic(
        preprocess_net=Net(state_shape=obs_shape, hidden_sizes=(64, 64), activation=torch.nn.Tanh))

    def dist(loc_scale: tuple[torch.Tensor, torch.Tensor]):
        return Independent(Normal(*loc_scale), 1)

    policy = ProbabilisticActorPolicy(actor=actor, dist_fn=dist, action_space=env.action_space,
                                      action_bound_method="clip", deterministic_eval=True)
    algorithm = PPO(policy=policy, critic=critic, optim=AdamOptimizerFactory(lr=3e-4), gamma=0.99)
    params = OnPolicyTrainerParams(
        training_collector=Collector(algorithm, train_envs, VectorReplayBuffer(steps_per_epoch, n_envs)),
        test_collector=Collector(algorithm, test_envs),
        max_epochs=epochs,
        epoch_num_steps=steps_per_epoch,
        collection_step_num_env_steps=steps_per_epoch // 2,
        update_step_num_repetitions=2,
        batch_size=128,
        test_step_num_episodes=2,
        show_progress=False,
        verbose=False,
    )
    return algorithm, algorithm.run_training(params), env


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="Triangle", help="the <Scenario> of FormationEnvs/<Scenario>-v1")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--steps-per-epoch", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    _algo, stats, _env = train(args.scenario, args.epochs, args.steps_per_epoch, seed=args.seed)
    print(f"PPO on FormationEnvs/{args.scenario}-v1: {stats.update_step} update steps, "
          f"{stats.train_step} env steps, best test return {stats.best_reward:.3f}")


if __name__ == "__main__":
    main()
