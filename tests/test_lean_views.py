"""The views' fast paths give what the plain code gives: the ParallelEnv's infos (one
compiled call and one ``tolist()``) equal ``agent_info`` dict by dict, key order and types
included;
``robot_mean`` is the mean over robots summed in robot order, and ``StepResult.robot_means``
(computed by the step kernel) equals it array by array."""

from __future__ import annotations

import numpy as np
import pytest

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.envs.infos import agent_info, agent_infos, info_arrays
from formation_envs.rewards import robot_mean
from formation_envs.sim import make_sim


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "grid_nine", "procedural"])
def test_parallel_env_infos_are_agent_info(name, precision):
    """The compiled per-robot rows equal the plain per-key code (``agent_info`` over
    ``info_arrays``), after a reset and after steps, in every env of a batch."""
    env = fe.parallel_env(name, precision=precision)
    env.reset(seed=1)
    sim = env.sim
    want = [agent_info(info_arrays(sim, None), 0, i) for i in range(sim.m)]
    assert agent_infos(sim, None, 0) == want
    for k in range(3):
        result = sim.step(ExpertPolicy(sim).controls(sim.observe()) * (k - 1))
        arrays = info_arrays(sim, result)
        want = [agent_info(arrays, 0, i) for i in range(sim.m)]
        got = agent_infos(sim, result, 0)
        assert got == want
        for g, w in zip(got, want, strict=True):
            assert list(g) == list(w)
            assert all(type(g[key]) is type(w[key]) for key in g)
    _, _, _, _, infos = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    assert list(infos) == env.possible_agents
    assert list(infos[env.possible_agents[0]]) == list(want[0])
    batch = make_sim(scenarios.get(name, precision=precision), num_envs=4, seed=2)
    result = batch.step(ExpertPolicy(batch).controls(batch.observe()))
    arrays = info_arrays(batch, result)
    for b in range(4):
        assert agent_infos(batch, result, b) == [agent_info(arrays, b, i) for i in range(batch.m)]


def test_robot_mean_sums_in_robot_order():
    rng = np.random.default_rng(0)
    for m in (1, 3, 9):
        a = rng.normal(size=(50, m))
        want = np.array([sum(float(v) for v in row) / m for row in a])
        np.testing.assert_array_equal(robot_mean(a), want)
        np.testing.assert_allclose(robot_mean(a), a.mean(axis=1), rtol=1e-15, atol=1e-15)
    assert robot_mean(a.astype(np.float32)).dtype == np.float32


@pytest.mark.parametrize("name", ["column_obstacles", "procedural"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_step_result_robot_means_match_each_array(name, precision):
    """The step kernel's means over the robots (``StepResult.means``) equal a plain sum of
    each robot's stored value in robot order, divided by m, for every row of the table."""
    sim = make_sim(scenarios.get(name, precision=precision), num_envs=5, seed=0)
    result = sim.step(ExpertPolicy(sim).controls(sim.observe()))
    assert result.means.dtype == np.dtype(precision)
    reward, terms = result.robot_means()
    np.testing.assert_array_equal(reward, robot_mean(result.reward))
    assert list(terms) == list(result.terms)
    for key, value in terms.items():
        plain = np.array([sum(float(v) for v in row) / sim.m for row in result.terms[key]])
        np.testing.assert_array_equal(value, plain.astype(precision))
