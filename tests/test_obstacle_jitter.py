"""``obstacle_jitter``: every reset moves each env's obstacles, inside the one batched simulator.

Oracles: each env of a jittered batch must step exactly like a fixed scenario whose config
holds that env's moved obstacles (built through the public config, not the jitter path),
stepped alone from the same seed; the shifts must be uniform in ``±obstacle_jitter`` per
axis and reproducible from the seed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy, as_actor
from formation_envs.config import ScenarioConfig, with_overrides
from formation_envs.envs.parallel import parallel_env
from formation_envs.rollout import record_episodes, simulate
from formation_envs.sim import FormationSim

JITTER = 0.2


def _jittered(**extra) -> ScenarioConfig:
    return with_overrides(scenarios.get("triangle_obstacle"), obstacle_jitter=JITTER, **extra)


def _step(sim: FormationSim, steps: int):
    """``steps`` expert steps: poses, observations, rewards and clearances ``(B, T, ...)``."""
    poses, obs, rewards, clearance = [], [], [], []
    for _ in range(steps):
        u = ExpertPolicy(sim).controls(sim.observe())
        result = sim.step(u)
        poses.append(sim.pose.copy())
        obs.append(sim.observe())
        rewards.append(result.reward.copy())
        clearance.append(sim.metrics(full=False)["clearance"])
    return [np.stack(a, axis=1) for a in (poses, obs, rewards, clearance)]


def test_each_env_steps_like_its_moved_task_alone():
    config, b = _jittered(), 4
    batch = FormationSim(config, num_envs=b, seed=10)
    tasks = batch.tasks
    nominal = np.asarray(scenarios.get("triangle_obstacle").obstacles)
    moved = np.array([t.obstacles for t in tasks])
    assert np.all(np.abs(moved[..., :2] - nominal[None, :, :2]) > 0)  # every env's moved
    assert len({t.obstacles for t in tasks}) == b
    got = _step(batch, 150)
    for i, task in enumerate(tasks):
        assert task.obstacle_jitter == 0.0 and task.obstacles == tuple(map(tuple, moved[i]))
        alone = FormationSim(task, num_envs=1, seed=10 + i)  # the same start noise comes first
        want = _step(alone, 150)
        for name, g, w in zip(("poses", "obs", "rewards", "clearance"), got, want, strict=True):
            np.testing.assert_array_equal(g[i], w[0], err_msg=f"env {i}: {name}")
    # the expert came within the obstacles' activation range: the obstacles mattered
    assert np.nanmin(got[3]) < config.obstacle_activation


def test_random_controls_rowwise_against_alone():
    config, b, steps = _jittered(), 3, 100
    batch = FormationSim(config, num_envs=b, seed=5)
    controls = np.random.default_rng(1).uniform(-1, 1, (steps, b, config.m, 2)) * config.action_scale
    alone = [FormationSim(t, num_envs=1, seed=5 + i) for i, t in enumerate(batch.tasks)]
    for k in range(steps):
        r = batch.step(controls[k])
        for i, sim in enumerate(alone):
            ri = sim.step(controls[k, i:i + 1])
            np.testing.assert_array_equal(batch.pose[i], sim.pose[0])
            np.testing.assert_array_equal(r.reward[i], ri.reward[0])
            np.testing.assert_array_equal(batch.observe()[i], sim.observe()[0])


def test_shifts_are_uniform_in_the_jitter_box_and_follow_the_seed():
    config = _jittered()
    nominal = np.asarray(config.obstacles)
    sim = FormationSim(config, num_envs=8, seed=0)
    shifts = []
    for _ in range(100):
        sim.reset()
        assert sim.obstacles.shape == (8, 1, 3)
        assert np.all(sim.obstacles[..., 2] == nominal[None, :, 2])
        shifts.append(sim.obstacles[:, 0, :2] - nominal[0, :2])
    shifts = np.concatenate(shifts)
    assert np.all(np.abs(shifts) <= JITTER)
    np.testing.assert_allclose(shifts.mean(axis=0), 0.0, atol=0.02)
    np.testing.assert_allclose(shifts.std(axis=0), JITTER / np.sqrt(3.0), rtol=0.08)
    assert abs(np.corrcoef(shifts.T)[0, 1]) < 0.1
    a, b = FormationSim(config, num_envs=3, seed=42), FormationSim(config, num_envs=3, seed=42)
    np.testing.assert_array_equal(a.obstacles, b.obstacles)
    before = a.obstacles.copy()
    a.reset(mask=np.array([False, True, False]))
    np.testing.assert_array_equal(a.obstacles[[0, 2]], before[[0, 2]])
    assert not np.array_equal(a.obstacles[1], before[1])
    assert a.tasks[1].obstacles == tuple(map(tuple, a.obstacles[1]))


def test_no_jitter_keeps_the_fixed_read_outs():
    sim = FormationSim(scenarios.get("triangle_obstacle"), num_envs=2, seed=0)
    assert sim.tasks is None and sim.obstacles.shape == (1, 3)
    jittered_free = FormationSim(with_overrides(scenarios.get("triangle"), obstacle_jitter=0.3),
                                 num_envs=2, seed=0)  # no obstacles: nothing to move
    assert jittered_free.tasks is None and jittered_free.obstacles.shape == (0, 3)


def test_recordings_carry_each_episodes_obstacles():
    config = _jittered(max_cycles=60)
    rec = record_episodes(config, as_actor("expert", config), seeds=[3, 4])
    assert rec.obstacles.shape == (2, 1, 3)
    for k, seed in enumerate((3, 4)):
        traj = rec.trajectory(k)
        np.testing.assert_array_equal(traj.obstacles, rec.obstacles[k])
        alone = simulate(traj.config, seed=seed)  # the episode's task, fixed, run on its own
        np.testing.assert_array_equal(traj.poses, alone.poses)


def test_parallel_env_state_holds_its_moved_obstacles():
    env = parallel_env(_jittered())
    env.reset(seed=7)
    state = env.state()
    assert env.state_space.contains(state)
    np.testing.assert_allclose(state[-3:], env.sim.obstacles[0, 0], rtol=1e-6)  # float32 state
    first = env.sim.obstacles.copy()
    env.reset(seed=8)
    assert not np.array_equal(env.sim.obstacles, first)


@pytest.mark.parametrize(("overrides", "match"), [
    ({"obstacle_jitter": -0.1}, "obstacle_jitter"),
    ({"obstacle_jitter": float("nan")}, "obstacle_jitter"),
    ({"obstacle_jitter": 50.0}, "obstacle_jitter"),
    ({"obstacle_jitter": 0.9}, "obstacle_jitter"),  # would reach the front robot's start
])
def test_bad_jitter_is_refused(overrides, match):
    with pytest.raises(ValueError, match=match):
        with_overrides(scenarios.get("triangle_obstacle"), **overrides)


def test_procedural_refuses_jitter():
    with pytest.raises(ValueError, match="obstacle_jitter: must be 0 for a procedural"):
        dataclasses.replace(scenarios.get("procedural"), obstacle_jitter=0.1)
