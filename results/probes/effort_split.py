"""Where a run's control effort comes from: python results/probes/effort_split.py SPLIT RUN...

For each policy, 10 episodes of `triangle_obstacle` (seeds 1000-1009): the mean of v̂²/2 and
ω̂²/2 (the two halves of the `control_effort` metric), the share of steps with |ω̂| > 0.9 and
the share of steps where the commanded turn rate changes sign.
"""
import sys

import numpy as np

from baselines.policies import load_actor, policy_config
from baselines.rollout import run_episodes
from formation_envs import scenarios

split = sys.argv[1]
for spec in sys.argv[2:]:
    cfg = scenarios.get("triangle_obstacle", split=split)
    actor, info = load_actor(spec, cfg)
    cfg = policy_config(cfg, info)
    r = run_episodes(cfg, actor, 10, seed=1000)
    vs, ws, sat, flips = [], [], [], []
    for k in range(len(r.lengths)):
        T = int(r.lengths[k])
        u = r.arrays["controls"][k, :T]  # (T, m, 2)
        vh, wh = u[..., 0] / cfg.v_max, u[..., 1] / cfg.omega_max
        vs.append((vh**2 / 2).mean())
        ws.append((wh**2 / 2).mean())
        sat.append((np.abs(wh) > 0.9).mean())
        flips.append((np.sign(wh[1:]) != np.sign(wh[:-1])).mean())
    print(f"{spec}: v^2/2 {np.mean(vs):.4f}  w^2/2 {np.mean(ws):.4f}  |w|>0.9 {np.mean(sat):.3f}  "
          f"omega sign flips per step {np.mean(flips):.3f}  v_max {cfg.v_max} omega_max {cfg.omega_max}")
