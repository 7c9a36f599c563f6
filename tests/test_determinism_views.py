"""The same seed gives the same trajectory in every view: single Gymnasium env, PettingZoo
ParallelEnv and AEC env, Gymnasium vector env, SB3 VecEnv and simulate()."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe

SEED, STEPS = 9, 60


def _actions(m: int) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (STEPS, m, 2)).astype(np.float32)


@pytest.mark.parametrize("action_mode", ["direct", "residual", "increment", "lowpass"])
@pytest.mark.parametrize("name", ["triangle_obstacle", "square_figure_eight"])
def test_all_views_agree(name, action_mode):
    kw = {"action_mode": action_mode}
    cfg = fe.scenarios.get(name, **kw)
    acts = _actions(cfg.m)
    poses = {}

    env = gym.make(fe.env_id(name), **kw)
    env.reset(seed=SEED)
    out = []
    for a in acts:
        env.step(a.reshape(-1))
        out.append(env.unwrapped.sim.pose[0].copy())
    poses["gym"] = np.stack(out)

    par = fe.parallel_env(name, **kw)
    par.reset(seed=SEED)
    out = []
    for a in acts:
        par.step(dict(zip(par.possible_agents, a, strict=True)))
        out.append(par.sim.pose[0].copy())
    poses["parallel"] = np.stack(out)

    aec = fe.env(name, **kw)
    aec.reset(seed=SEED)
    out = []
    for a in acts:
        for i in range(cfg.m):
            aec.step(a[i])
        out.append(aec.unwrapped.sim.pose[0].copy())
    poses["aec"] = np.stack(out)

    vec = gym.make_vec(fe.env_id(name), num_envs=3, **kw)
    vec.reset(seed=SEED - 1)  # copy 1 gets SEED
    out = []
    for a in acts:
        vec.step(np.stack([np.zeros(2 * cfg.m), a.reshape(-1), np.zeros(2 * cfg.m)]))
        out.append(vec.unwrapped.sim.pose[1].copy())
    poses["vector"] = np.stack(out)

    pytest.importorskip("stable_baselines3")
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    sb3 = FormationSB3VecEnv(name, num_envs=1, seed=SEED, **kw)
    sb3.reset()
    out = []
    for a in acts:
        sb3.step(a)
        out.append(sb3.sim.pose[0].copy())
    poses["sb3"] = np.stack(out)

    fixed = iter(acts)
    traj = fe.simulate(name, policy=lambda obs: next(fixed), steps=STEPS - 1, seed=SEED, **kw)
    poses["simulate"] = traj.poses[1:]

    for key, value in poses.items():
        np.testing.assert_array_equal(value[: STEPS - 1], poses["gym"][: STEPS - 1], err_msg=key)
