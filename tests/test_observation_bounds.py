"""Observations always lie in their (bounded) spaces, over long random and expert rollouts."""

from __future__ import annotations

import numpy as np
import pytest

import formation_envs as fe
from formation_envs import ExpertPolicy
from formation_envs.envs.vector import FormationVectorEnv


@pytest.mark.parametrize("name", fe.scenarios.names())
@pytest.mark.parametrize("policy", ["random", "expert"])
def test_observations_stay_in_their_space(name, policy):
    envs = FormationVectorEnv(name, num_envs=4, max_cycles=400)
    space = envs.single_observation_space
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    expert = ExpertPolicy(envs)
    rng = np.random.default_rng(0)
    obs, _ = envs.reset(seed=0)
    for _ in range(900):  # more than two episodes of random actions
        assert all(space.contains(o) for o in obs)
        a = expert.predict(obs)[0] if policy == "expert" else rng.uniform(-1, 1, size=envs.action_space.shape)
        obs, r, _term, _trunc, _info = envs.step(a)
        assert np.all(np.isfinite(r))
