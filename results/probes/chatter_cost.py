"""What the default reward charges for steering chatter: python results/probes/chatter_cost.py

The expert with +-d * omega_max added to its turn rate, alternating every step, on
`triangle_obstacle`'s train split (20 episodes, seeds 1000-1019): the return per robot and
episode, the control effort and the tail tracking error [m].
"""
import numpy as np

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.actions import to_actions
from formation_envs.actors import ExpertPolicy, FunctionPolicy
from formation_envs.metrics import episode_metrics

config = scenarios.get("triangle_obstacle")
for d in (0.0, 0.1, 0.25, 0.5):
    returns, efforts, tails = [], [], []
    for seed in range(1000, 1020):
        expert, step = ExpertPolicy(config), [0]

        def chattering(obs, expert=expert, step=step, d=d):
            u = expert.controls(obs)
            step[0] += 1
            u[:, 1] += (1 if step[0] % 2 else -1) * d * config.omega_max
            return to_actions(u, config)

        traj = fe.simulate(config, FunctionPolicy(chattering), seed=seed)
        metrics = episode_metrics(traj.arrays(), config, traj.terminated_at)
        returns.append(traj.rewards.sum(axis=0).mean())
        efforts.append(metrics["control_effort"])
        tails.append(metrics["tail_tracking_error"])
    print(f"chatter {d:.2f}: return {np.mean(returns):7.2f}  effort {np.mean(efforts):.4f}  "
          f"tail {np.mean(tails):.4f}")
