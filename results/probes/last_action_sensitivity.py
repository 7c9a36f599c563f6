"""How a policy's mean turn action depends on the turn rate it observes it last commanded:
python results/probes/last_action_sensitivity.py RUN...

One `triangle_obstacle` episode (train split, seed 1000) under the policy; at every step the
derivative of its turn action by the observed last turn rate (normalised by omega_max), by
central differences of +-0.2 omega_max.
"""
import sys

import numpy as np

import formation_envs as fe
from baselines.policies import load_actor, policy_config
from formation_envs import scenarios
from formation_envs.observations import ObservationLayout

for run in sys.argv[1:]:
    config = scenarios.get("triangle_obstacle")
    actor, info = load_actor(run, config)
    config = policy_config(config, info)
    slot = ObservationLayout.from_config(config)["last_action"].start + 1
    env = fe.parallel_env(config)
    observations, _ = env.reset(seed=1000)
    slopes = []
    while env.agents:
        obs = np.stack(list(observations.values())).astype(np.float32)
        action = actor.predict(obs, deterministic=True)[0]
        up, down = obs.copy(), obs.copy()
        up[:, slot] += 0.2 * config.omega_max
        down[:, slot] -= 0.2 * config.omega_max
        slopes.append((actor.predict(up, deterministic=True)[0][:, 1]
                       - actor.predict(down, deterministic=True)[0][:, 1]) / 0.4)
        observations = env.step(dict(zip(env.agents, action, strict=True)))[0]
    s = np.concatenate(slopes)
    print(f"{run}: d a_omega / d (last omega / omega_max): median {np.median(s):.2f}, "
          f"q10 {np.quantile(s, 0.1):.2f}, q90 {np.quantile(s, 0.9):.2f}, "
          f"share below -1 {(s < -1).mean():.2f}")
