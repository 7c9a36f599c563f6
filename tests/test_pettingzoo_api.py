"""PettingZoo: the official API, seed, render and max_cycles tests for every scenario, and
our own multi-step determinism test (the official seed test only compares the first step)."""

from __future__ import annotations

import functools
import types
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

import formation_envs as fe

NAMES = fe.scenarios.names()


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kwargs)
    return [str(w.message) for w in caught]


@pytest.mark.parametrize("name", NAMES)
def test_parallel_api(name):
    assert _quiet(parallel_api_test, fe.parallel_env(name), num_cycles=300) == []


@pytest.mark.parametrize("name", NAMES)
def test_aec_api(name):
    assert _quiet(api_test, fe.env(name), num_cycles=100) == []


@pytest.mark.parametrize("name", NAMES)
def test_parallel_seed(name):
    assert _quiet(parallel_seed_test, functools.partial(fe.parallel_env, name)) == []


@pytest.mark.parametrize("name", NAMES)
def test_max_cycles(name):
    mod = types.SimpleNamespace(parallel_env=functools.partial(fe.parallel_env, name),
                                env=functools.partial(fe.env, name))
    max_cycles_test(mod)


@pytest.mark.parametrize("name", NAMES)
def test_render(name):
    render_test(lambda render_mode=None: fe.env(name, render_mode=render_mode))


def _rollout(env, seed: int, steps: int):
    obs, _ = env.reset(seed=seed)
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(seed + i)
    record = [obs]
    for _ in range(steps):
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, term, trunc, info = env.step(actions)
        record.append((obs, rew, term, trunc, info))
        if not env.agents:
            break
    return record, env.state()


@pytest.mark.parametrize("name", ["triangle", "wedge_waypoints"])
def test_multi_step_determinism(name):
    a, state_a = _rollout(fe.parallel_env(name), seed=7, steps=150)
    b, state_b = _rollout(fe.parallel_env(name), seed=7, steps=150)
    c, _ = _rollout(fe.parallel_env(name), seed=8, steps=150)
    assert len(a) == len(b) == 151
    from gymnasium.utils.env_checker import data_equivalence

    for step_a, step_b in zip(a, b, strict=True):
        assert data_equivalence(step_a, step_b)
    np.testing.assert_array_equal(state_a, state_b)
    assert not data_equivalence(a[-1][0], c[-1][0])
    # reset(seed) restarts the same episode on a used env
    env = fe.parallel_env(name)
    _rollout(env, seed=3, steps=20)
    again, _ = _rollout(env, seed=7, steps=150)
    for step_a, step_b in zip(a, again, strict=True):
        assert data_equivalence(step_a, step_b)


def test_agents_state_and_infos():
    env = fe.parallel_env("triangle_obstacle")
    obs, infos = env.reset(seed=0)
    assert env.agents == ["robot_0", "robot_1", "robot_2"]
    assert env.state().shape == env.state_space.shape
    assert env.state_space.contains(env.state())
    _obs, rew, term, _trunc, infos = env.step({a: np.zeros(2) for a in env.agents})
    info = infos["robot_1"]
    assert set(info) >= {"rho", "F_refs", "F_robots", "leader_s", "clearance", "separation",
                         "reward_tracking", "path_progress"}
    terms = [v for k, v in info.items() if k.startswith("reward_")]
    assert rew["robot_1"] == pytest.approx(sum(terms))
    assert isinstance(term["robot_0"], bool) and isinstance(rew["robot_0"], float)


def test_bad_actions_name_the_agent():
    env = fe.parallel_env("triangle")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing action for robot_2"):
        env.step({"robot_0": np.zeros(2), "robot_1": np.zeros(2)})
    with pytest.raises(ValueError, match="robot_1.*shape"):
        env.step({"robot_0": np.zeros(2), "robot_1": np.zeros(3), "robot_2": np.zeros(2)})
    with pytest.raises(ValueError, match="non-finite value nan for robot_0"):
        env.step({"robot_0": np.array([np.nan, 0]), "robot_1": np.zeros(2), "robot_2": np.zeros(2)})
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({"robot_9": np.zeros(2)})
