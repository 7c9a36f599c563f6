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
from formation_envs.actions import ControlBuffer, to_controls
from formation_envs.actors import ExpertPolicy
from formation_envs.envs.displays import column_dict, nested_dict, positional_dict
from formation_envs.envs.infos import AgentInfoReader, agent_info, agent_infos, info_arrays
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


@pytest.mark.parametrize("mode", ["direct", "residual", "increment", "lowpass", "robotarium"])
def test_parallel_env_step_is_the_plain_path(mode):
    """A ParallelEnv step (the control buffer's one compiled scaling call, the dict
    displays) gives what the plain code gives on a twin simulator: the controls of
    ``to_controls`` on the stacked actions (with the residual, increment and lowpass modes'
    observations), the step's rewards by agent, fresh observation arrays equal to ``observe``, and the
    actions written (out of the box, NaN with ``invalid_actions="zero"``, lists) as
    numpy would convert them."""
    kwargs = dict(invalid_actions="zero")
    if mode in ("residual", "increment", "lowpass"):
        kwargs["action_mode"] = mode
    if mode == "robotarium":
        kwargs["preset"] = "robotarium"
    env = fe.parallel_env("triangle_obstacle", **kwargs)
    twin = make_sim(env.config, num_envs=1, seed=0)
    env.reset(seed=3)
    twin.reset(seeds=[3])
    rng = np.random.default_rng(0)
    kept = []
    for k in range(40):
        a = rng.uniform(-1.5, 1.5, (env.config.m, 2)).astype(np.float32)
        if k % 7 == 3:
            a[1, 0] = np.nan
        actions = {agent: (a[i].tolist() if k % 5 == 1 else a[i])
                   for i, agent in enumerate(env.possible_agents)}
        obs, rewards, terms, truncs, infos = env.step(actions)
        base = twin.observe() if mode in ("residual", "increment", "lowpass") else None
        result = twin.step(to_controls(a.astype(np.float64)[None], env.config, base))
        np.testing.assert_array_equal(env.sim.pose, twin.pose)
        np.testing.assert_array_equal(env.sim.applied, twin.applied)
        assert rewards == dict(zip(env.possible_agents, result.reward[0].tolist(), strict=True))
        assert all(type(r) is float for r in rewards.values())
        want_obs = twin.observe(env.config.observation.dtype)[0]
        assert list(obs) == env.possible_agents
        for i, agent in enumerate(env.possible_agents):
            np.testing.assert_array_equal(obs[agent], want_obs[i])
            assert obs[agent].dtype == want_obs.dtype
        assert infos[env.possible_agents[0]]["invalid_actions"] == int(twin.invalid_actions[0])
        for flags, want in ((terms, result.terminated[0]), (truncs, result.truncated[0])):
            assert flags == dict.fromkeys(env.possible_agents, bool(want))
            assert all(type(f) is bool for f in flags.values())
            flags[env.possible_agents[0]] = "mutated by the caller"  # a fresh dict each step
        kept.append({agent: o.copy() for agent, o in obs.items()})
        kept.append(obs)
        if not env.agents:
            break
    for copy, obs in zip(kept[::2], kept[1::2], strict=True):  # later steps wrote no earlier obs
        for agent in obs:
            np.testing.assert_array_equal(copy[agent], obs[agent])


@pytest.mark.parametrize("bad", [0.5, np.zeros((1, 2)), np.zeros((2, 1)), np.zeros(3), "ab",
                                 "12", b"12", None, [0.1], np.array(["a", "b"]), {0.1, 0.2}])
def test_parallel_env_refuses_malformed_actions(bad):
    """The step's fast path (arrays of 2 written row by row) hands anything that is not 2
    numbers to the diagnosis: a ``ValueError`` that names the agent."""
    env = fe.parallel_env("triangle")
    env.reset(seed=0)
    actions = {agent: np.zeros(2, dtype=np.float32) for agent in env.agents}
    actions["robot_1"] = bad
    with pytest.raises(ValueError, match="robot_1"):
        env.step(actions)
    actions["robot_1"] = np.zeros(2)
    del actions["robot_2"]
    actions["robot_9"] = np.zeros(2)
    with pytest.raises(ValueError, match="unknown agents"):
        env.step(actions)


def test_dict_displays_equal_plain_dicts():
    """The generated displays build what ``dict(zip(...))`` builds, key order included,
    for any keys ``repr`` can write (quotes, backslashes, ints, None)."""
    keys = ["robot_0", "it's", 'say "hi"', "back\\slash", 3, None, "é"]
    values = list(range(len(keys)))
    assert list(positional_dict(keys)(values).items()) == list(zip(keys, values, strict=True))
    rows = [[10 * i + j for j in range(5)] for i in range(len(keys))]
    assert column_dict(keys, 4)(rows) == {key: row[4] for key, row in zip(keys, rows, strict=True)}
    inner = ["a", "shared'1", "b", 7, "shared2", "c"]
    shared = ["shared2", "shared'1"]
    got = nested_dict(keys, inner, shared)(rows, "S2", "S1")
    plain_keys = [k for k in inner if k not in shared]
    for key, row in zip(keys, rows, strict=True):
        want = dict(zip(plain_keys, row, strict=False))
        want.update({"shared2": "S2", "shared'1": "S1"})
        assert list(got[key].items()) == [(k, want[k]) for k in inner]
    assert len({id(d) for d in got.values()}) == len(keys)  # a fresh dict per key
    with pytest.raises(ValueError, match="shared"):
        nested_dict(keys, inner, ["nope"])


def test_control_buffer_is_the_action_mapping():
    """``ControlBuffer``'s compiled scaling is the mapping written out independently:
    clip to [-1, 1], times (v_max, omega_max), non-finite entries unchanged; it reuses
    its buffer; with a wheel limit it is ``to_controls`` itself."""
    config = scenarios.get("triangle")
    buffer = ControlBuffer(config, (2, config.m))
    assert buffer.plain
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, (2, config.m, 2))
    a[0, 1, 1], a[1, 2, 0] = np.inf, np.nan
    buffer.actions[...] = a
    got = buffer()
    want = np.clip(a, -1, 1) * np.array([config.v_max, config.omega_max])
    want[~np.isfinite(a)] = a[~np.isfinite(a)]
    np.testing.assert_array_equal(got, want)
    assert buffer() is got
    robotarium = scenarios.get("triangle", preset="robotarium")
    wheel = ControlBuffer(robotarium, (1, robotarium.m))
    assert not wheel.plain
    wheel.actions[...] = a[:1]
    np.testing.assert_array_equal(wheel(), to_controls(a[:1], robotarium))


def test_step_helpers_survive_a_pickle():
    """The control buffer and the info reader pickle to working copies (their views and
    generated displays are rebuilt, not copied apart from their buffers)."""
    import pickle

    config = scenarios.get("triangle")
    buffer = pickle.loads(pickle.dumps(ControlBuffer(config, (1, config.m))))
    buffer.actions[0, 0] = (0.5, -0.5)
    np.testing.assert_array_equal(buffer()[0, 0], [0.5 * config.v_max, -0.5 * config.omega_max])
    sim = make_sim(config, num_envs=1, seed=0)
    result = sim.step(np.zeros((1, config.m, 2)))
    reader, clone_sim = pickle.loads(pickle.dumps((AgentInfoReader(sim, 0, "abc"), sim)))
    rewards, infos = reader.rewards_and_infos(result)
    plain = info_arrays(sim, result)  # the per-key code, on the original simulator
    assert infos == {name: agent_info(plain, 0, i) for i, name in enumerate("abc")}
    assert rewards == dict(zip("abc", result.reward[0].tolist(), strict=True))
