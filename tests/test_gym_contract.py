"""Gymnasium contracts, checked against Gymnasium's documented behaviour.

* ``register(max_episode_steps=...)`` / ``make`` / ``make_vec`` (``gymnasium.envs.registration``):
  ``make`` wraps ``TimeLimit(max_episode_steps)`` (``-1``: none) and ``env.spec`` reports it;
  ``make_vec(vectorization_mode="sync")`` builds ``SyncVectorEnv`` over ``make``'s envs, which
  is the oracle the batched env is compared with.
* ``Env.reset(seed=...)`` seeds ``np_random`` (``gymnasium.utils.seeding.np_random``), and the
  start must be drawn from it; ``options`` is the documented extra-reset-information dict.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.envs.vector import FormationVectorEnv

ID = "FormationEnvs/Triangle-v1"


def _single_lengths(env, episodes: int, limit: int) -> list[tuple[int, bool, bool]]:
    """(steps, terminated, truncated) of each episode of a single env under zero actions."""
    out = []
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(episodes):
        for k in range(1, limit + 1):
            *_, term, trunc, _ = env.step(zero)
            if term or trunc:
                out.append((k, bool(term), bool(trunc)))
                env.reset()
                break
        else:
            out.append((limit, False, False))
    return out


def _vector_lengths(envs, episodes: int, limit: int) -> list[tuple[int, bool, bool]]:
    """The same for copy 0 of a NEXT_STEP-autoreset vector env."""
    out = []
    envs.reset(seed=0)
    zero = np.zeros(envs.action_space.shape, dtype=np.float32)
    k = 0
    while len(out) < episodes:
        *_, term, trunc, _ = envs.step(zero)
        k += 1
        if term[0] or trunc[0]:
            out.append((k, bool(term[0]), bool(trunc[0])))
            envs.step(zero)  # the autoreset step
            k = 0
        elif k >= limit:
            out.append((limit, False, False))
            k = 0
    return out


def test_every_scenario_is_registered_with_its_max_cycles():
    names = scenarios.names()
    assert fe.env_ids() == [fe.env_id(n) for n in names]
    for name in names:
        spec = gym.spec(fe.env_id(name))
        assert spec.max_episode_steps == scenarios.get(name).max_cycles
        assert spec.kwargs == {"scenario": name}


@pytest.mark.parametrize("kwargs", [{}, {"max_episode_steps": 7}, {"max_cycles": 5},
                                    {"max_cycles": 5, "max_episode_steps": 9},
                                    {"max_cycles": 9, "max_episode_steps": 4}])
def test_make_and_make_vec_agree_on_the_time_limit(kwargs):
    registered = gym.spec(ID).max_episode_steps
    expected_len = min(kwargs.get("max_cycles", registered),
                       kwargs.get("max_episode_steps", registered))
    expected_spec = kwargs.get("max_episode_steps", registered)
    env = gym.make(ID, **kwargs)
    envs = gym.make_vec(ID, num_envs=2, **kwargs)
    sync = gym.make_vec(ID, num_envs=2, vectorization_mode="sync", **kwargs)
    assert isinstance(envs, FormationVectorEnv)
    assert env.spec.max_episode_steps == envs.spec.max_episode_steps == expected_spec
    lengths = _single_lengths(env, 2, expected_len + 5)
    assert lengths == _vector_lengths(envs, 2, expected_len + 5) == _vector_lengths(
        sync, 2, expected_len + 5)
    assert [k for k, _, trunc in lengths if trunc] == [expected_len] * 2


def test_max_episode_steps_beyond_the_scenarios_max_cycles():
    n = gym.spec(ID).max_episode_steps + 3  # longer than the env's own default limit
    env = gym.make(ID, max_episode_steps=n)
    envs = gym.make_vec(ID, num_envs=1, max_episode_steps=n)
    assert env.spec.max_episode_steps == envs.spec.max_episode_steps == n
    assert _single_lengths(env, 1, n + 2) == _vector_lengths(envs, 1, n + 2) == [(n, False, True)]


def test_minus_one_means_no_time_limit_in_both():
    n = gym.spec(ID).max_episode_steps + 2
    env = gym.make(ID, max_episode_steps=-1)
    envs = gym.make_vec(ID, num_envs=1, max_episode_steps=-1)
    assert not isinstance(env, gym.wrappers.TimeLimit)
    assert env.spec.max_episode_steps is None and envs.spec.max_episode_steps is None
    assert _single_lengths(env, 1, n) == _vector_lengths(envs, 1, n) == [(n, False, False)]


def test_time_limit_on_a_terminating_step_reads_as_timelimit():
    """TimeLimit sets truncated at step N even when the env terminates there; so must make_vec."""
    probe = gym.make(ID, max_episode_steps=-1)
    expert = fe.ExpertPolicy(probe)
    obs, _ = probe.reset(seed=3)
    t, term = 0, False
    while not term and t < 5000:
        obs, _, term, _, _ = probe.step(expert(obs))
        t += 1
    assert term, "the expert should finish the triangle path"
    env = gym.make(ID, max_episode_steps=t)
    envs = gym.make_vec(ID, num_envs=1, max_episode_steps=t)
    obs, _ = env.reset(seed=3)
    vobs, _ = envs.reset(seed=3)
    for _ in range(t):
        obs, _, term, trunc, _ = env.step(expert(obs))
        vobs, _, vterm, vtrunc, _ = envs.step(expert(vobs))
    assert (term, trunc) == (True, True) == (bool(vterm[0]), bool(vtrunc[0]))


def test_bad_max_episode_steps_is_refused():
    with pytest.raises(ValueError, match="max_episode_steps"):
        FormationVectorEnv("triangle", max_episode_steps=0)


def test_direct_construction_keeps_max_cycles():
    env = fe.FormationGymEnv("triangle", max_cycles=4)
    assert _single_lengths(env, 1, 10) == [(4, False, True)]
    envs = FormationVectorEnv("triangle", num_envs=1, max_cycles=4)
    assert _vector_lengths(envs, 1, 10) == [(4, False, True)]


# -- seeding -------------------------------------------------------------------------------


def test_same_seed_same_start_and_different_seeds_differ():
    a, b = gym.make(ID), gym.make(ID)
    np.testing.assert_array_equal(a.reset(seed=5)[0], b.reset(seed=5)[0])
    assert not np.array_equal(a.reset(seed=5)[0], a.reset(seed=6)[0])
    assert a.unwrapped.np_random_seed == 6


def test_the_start_is_drawn_from_the_public_np_random():
    env = gym.make(ID)
    env.reset(seed=1)
    saved = copy.deepcopy(env.unwrapped.np_random)
    nxt, _ = env.reset()  # unseeded: keeps drawing from np_random
    other = gym.make(ID)
    other.reset(seed=99)
    other.unwrapped.np_random = saved  # Gymnasium's documented setter
    np.testing.assert_array_equal(other.reset()[0], nxt)
    assert other.unwrapped.sim.rngs[0] is other.unwrapped.np_random


def test_seeded_start_equals_the_other_views():
    """reset(seed=s) draws from seeding.np_random(s), the stream the simulator uses for seed s."""
    single = gym.make(ID).reset(seed=12)[0]
    vec = FormationVectorEnv("triangle", num_envs=2).reset(seed=11)[0][1]
    par, _ = fe.parallel_env("triangle").reset(seed=12)
    np.testing.assert_array_equal(single, vec)
    np.testing.assert_array_equal(single, np.concatenate(list(par.values())))


# -- options -------------------------------------------------------------------------------


def test_options_none_and_empty_are_accepted_and_unknown_keys_refused():
    env = gym.make(ID)
    np.testing.assert_array_equal(env.reset(seed=2)[0], env.reset(seed=2, options={})[0])
    with pytest.raises(ValueError, match="initial_poses"):
        env.reset(options={"low": -0.1})
    with pytest.raises(ValueError, match="options"):
        env.reset(options=[1, 2])
    envs = gym.make_vec(ID, num_envs=2)
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_masks": np.ones(2, bool)})


def test_initial_poses_option():
    env = gym.make(ID)
    m = env.unwrapped.config.m
    poses = np.array([[0.0, 0.0, 0.1], [0.5, 0.5, -0.2], [1.0, -0.5, 3.0]])[:m]
    obs, info = env.reset(seed=0, options={"initial_poses": poses})
    np.testing.assert_allclose(env.unwrapped.sim.pose[0], poses, atol=1e-12)
    np.testing.assert_allclose(info["rho"], 0.0, atol=1e-12)  # references start on the robots
    # the generator advanced as without the option: the next episode is the same
    plain = gym.make(ID)
    plain.reset(seed=0)
    np.testing.assert_array_equal(env.reset()[0], plain.reset()[0])
    with pytest.raises(ValueError, match=r"initial_poses.*\(3, 3\)"):
        env.reset(options={"initial_poses": np.zeros((2, 3))})
    envs = FormationVectorEnv("triangle", num_envs=2)
    vobs, _ = envs.reset(seed=0, options={"initial_poses": poses})
    np.testing.assert_array_equal(vobs[0], obs)
    np.testing.assert_array_equal(vobs[1], obs)
    with pytest.raises(ValueError, match="every copy"):
        envs.reset(options={"initial_poses": poses, "reset_mask": np.array([True, False])})


def test_check_env_with_options_and_seeds():
    env = gym.make(ID)
    check_env(env.unwrapped, skip_render_check=True)
