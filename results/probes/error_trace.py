"""Where a policy's tracking error lies along one episode: python results/probes/error_trace.py
SPLIT POLICY...

For each policy, episode 1000 of `triangle_obstacle` on SPLIT, every 20th step: the leader's
path parameter s [m], the largest tracking error max_i rho_i [m] and the smallest obstacle
clearance [m]. The `tail_tracking_error` metric is the largest rho over the last half of the
steps (T // 2 onwards), so this shows which part of the path falls into it.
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
    r = run_episodes(cfg, actor, 1, seed=1000)
    steps = int(r.lengths[0])
    rho = r.arrays["rho"][0, :steps].max(axis=1)
    clearance = r.arrays["clearance"][0, :steps]
    clearance = clearance.min(axis=tuple(range(1, clearance.ndim)))
    s = r.arrays["leader_s"][0, :steps].reshape(steps, -1)[:, 0]
    print(f"{spec}: {steps} steps, tail window from step {steps // 2}, tail {rho[steps // 2:].max():.3f} m "
          f"at step {steps // 2 + int(np.argmax(rho[steps // 2:]))}")
    for t in range(0, steps, 20):
        print(f"  step {t:3d}  s {s[t]:5.2f} m  max rho {rho[t]:.3f} m  clearance {clearance[t]:.3f} m")
