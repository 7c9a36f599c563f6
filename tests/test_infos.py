"""Infos are flat in every view: one number (or per-robot array) per key, reward terms as
``reward_<term>``; the Gymnasium views agree with each other and with the PettingZoo view.

Oracles: the documented contract (a robot's reward is the sum of its terms; the joint
reward is the mean over robots), the term list in ``formation_envs.rewards.REWARD_TERMS``,
and Gymnasium's own ``SyncVectorEnv`` for the vector layout.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe
from formation_envs.rewards import REWARD_TERMS

REWARD_KEYS = [f"reward_{t}" for t in REWARD_TERMS]


def _actions(seed: int, steps: int, m: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, size=(steps, m, 2)).astype(np.float32)


@pytest.mark.parametrize("name", fe.scenarios.names())
def test_parallel_infos_are_flat_numbers_with_every_reward_term(name):
    env = fe.parallel_env(name, max_cycles=5)
    _obs, infos = env.reset(seed=1)
    for info in infos.values():
        assert all(type(v) in (float, int) for v in info.values()), info
        assert [info[k] for k in REWARD_KEYS] == [0.0] * len(REWARD_KEYS)  # nothing earned yet
    for a in _actions(1, 3, env.config.m):
        _obs, rew, _term, _trunc, infos = env.step(dict(zip(env.possible_agents, a, strict=True)))
        for agent, info in infos.items():
            assert all(type(v) in (float, int) for v in info.values()), info
            assert [k for k in info if k.startswith("reward_")] == REWARD_KEYS
            assert rew[agent] == pytest.approx(sum(info[k] for k in REWARD_KEYS), rel=1e-12, abs=1e-12)
            assert isinstance(info["invalid_actions"], int) and isinstance(info["refinements"], int)


def test_gym_info_is_the_mean_of_the_parallel_infos():
    par = fe.parallel_env("triangle_obstacle")
    single = gym.make("FormationEnvs/TriangleObstacle-v1")
    par.reset(seed=4)
    single.reset(seed=4)
    for a in _actions(4, 4, 3):
        _o, rew, _t, _tr, infos = par.step(dict(zip(par.possible_agents, a, strict=True)))
        _o, r, _t, _tr, info = single.step(a.reshape(-1))
        assert "rewards" not in info
        for k in REWARD_KEYS:
            assert isinstance(info[k], float)
            assert info[k] == pytest.approx(np.mean([infos[ag][k] for ag in par.possible_agents]), abs=1e-12)
        assert r == pytest.approx(sum(info[k] for k in REWARD_KEYS), abs=1e-12)
        assert r == pytest.approx(np.mean(list(rew.values())), abs=1e-12)
        np.testing.assert_allclose(info["rho"], [infos[ag]["rho"] for ag in par.possible_agents])


def test_vector_infos_equal_sync_vector_env_over_single_envs():
    b = 2
    native = gym.make_vec("FormationEnvs/TriangleObstacle-v1", num_envs=b)
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("FormationEnvs/TriangleObstacle-v1")] * b)
    infos = [native.reset(seed=[7, 8])[1], sync.reset(seed=[7, 8])[1]]
    for a in _actions(7, 3, b * 3).reshape(3, b, 6):
        infos += [native.step(a)[-1], sync.step(a)[-1]]
    for got, want in zip(infos[0::2], infos[1::2], strict=True):
        assert sorted(got) == sorted(want)
        for k, v in want.items():
            np.testing.assert_allclose(got[k], v, rtol=1e-12, atol=1e-12, err_msg=k)
