"""A direct-mode policy with the lowpass filter put in front of its robots, not retrained:
python results/probes/lowpass_in_front.py RUN SPLIT BETA...

For each BETA (1 = the direct mode) 20 `triangle_obstacle` episodes (seeds 1000-1019) with
`action_mode="lowpass", residual_scale=BETA`: the mean tail error [m], control effort,
obstacle contact steps, smallest clearance [m] and time to finish [s].
"""
import sys

import numpy as np

import formation_envs as fe
from baselines.policies import load_actor
from formation_envs import scenarios
from formation_envs.metrics import episode_metrics

run, split = sys.argv[1], sys.argv[2]
KEYS = ("tail_tracking_error", "control_effort", "obstacle_collisions", "min_obstacle_clearance",
        "time_to_finish")
for beta in map(float, sys.argv[3:]):
    overrides = {"action_mode": "lowpass", "residual_scale": beta} if beta < 1 else {}
    config = scenarios.get("triangle_obstacle", split=split, **overrides)
    actor, _ = load_actor(run, config)  # the model's own interface is not applied: simulate
    rows = []
    for seed in range(1000, 1020):
        traj = fe.simulate(config, actor, seed=seed)
        rows.append(episode_metrics(traj.arrays(), config, traj.terminated_at))
    means = {k: round(float(np.nanmean([np.nan if r[k] is None else r[k] for r in rows])), 4)
             for k in KEYS}
    print(beta, means)
