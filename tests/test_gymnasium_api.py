"""Gymnasium: official checker on every registered ID, make_vec, the namespaced import path."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import formation_envs as fe
from formation_envs.envs.vector import FormationVectorEnv

IDS = fe.env_ids()


def test_one_id_per_scenario():
    assert IDS[:2] == ["FormationEnvs/Triangle-v1", "FormationEnvs/TriangleObstacle-v1"]
    assert len(IDS) == len(fe.scenarios.names())
    for ident in IDS:
        assert ident in gym.registry


@pytest.mark.parametrize("ident", IDS)
def test_gymnasium_check_env_passes_without_warnings(ident):
    env = gym.make(ident)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
        env.reset(seed=0)
        for _ in range(5):
            env.step(env.action_space.sample())  # through make()'s passive checker too
    messages = [str(w.message) for w in caught]
    assert messages == [], messages
    env.close()


def test_check_env_with_rendering():
    env = gym.make("FormationEnvs/Triangle-v1", render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


@pytest.mark.parametrize("ident", IDS)
def test_make_vec_returns_the_batched_env(ident):
    envs = gym.make_vec(ident, num_envs=3)
    assert isinstance(envs, FormationVectorEnv)
    obs, info = envs.reset(seed=1)
    assert obs.shape == (3, *envs.single_observation_space.shape)
    obs, reward, term, _trunc, _info = envs.step(envs.action_space.sample())
    assert reward.shape == term.shape == (3,) and envs.observation_space.contains(obs)
    envs.close()


def test_namespaced_make_without_prior_import():
    code = ("import gymnasium as gym; e = gym.make('formation_envs:FormationEnvs/Triangle-v1'); "
            "o, _ = e.reset(seed=0); print(o.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(45,)"


def test_overrides_through_make_and_bad_keys():
    env = gym.make("FormationEnvs/Triangle-v1", dt=0.02, gains={"gamma": 3.0}, max_cycles=7)
    assert env.unwrapped.config.dt == 0.02 and env.unwrapped.config.gains.gamma == 3.0
    env.reset(seed=0)
    for _k in range(7):
        *_, term, trunc, _ = env.step(np.zeros(6, dtype=np.float32))
    assert trunc and not term
    with pytest.raises(ValueError, match="gains.gama"):
        gym.make("FormationEnvs/Triangle-v1", gains={"gama": 3.0})


def test_sb3_check_env_on_the_gymnasium_view():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make("FormationEnvs/TriangleObstacle-v1").unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []
