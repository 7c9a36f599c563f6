"""Scenarios: registry, the paper's Fig. 2 behaviour, every scenario solved by the expert."""

from __future__ import annotations

import numpy as np
import pytest

import formation_envs as fe
from formation_envs import scenarios, simulate


def test_registry_lists_the_papers_figures_and_more():
    names = scenarios.names()
    assert names[:2] == ["triangle", "triangle_obstacle"]
    assert len(names) >= 6
    ms = {scenarios.get(n).m for n in names}
    assert max(ms) >= 8 and len(ms) >= 4
    assert len({type(scenarios.get(n).path).__name__ for n in names}) >= 4
    for n in names:
        cfg = scenarios.get(n)
        assert cfg.name == n and cfg.description
        assert scenarios.camel_case(n)[0].isupper()


def _side_of_obstacle(traj, i, ob):
    """Sign of the lateral offset of robot i from the obstacle where it passes it."""
    k = int(np.argmin(np.abs(traj.poses[:, i, 0] - ob[0])))
    return np.sign(traj.poses[k, i, 1] - ob[1])


@pytest.mark.parametrize("seed", range(5))
def test_fig2_robots_pass_on_both_sides_without_touching(seed):
    traj = simulate("triangle_obstacle", seed=seed)
    ob = traj.obstacles[0]
    # the leader's path goes straight through the obstacle
    path = traj.config.path.sample(500)
    assert np.linalg.norm(path - ob[:2], axis=1).min() < ob[2]
    assert np.linalg.norm(traj.leader - ob[:2], axis=1).min() < ob[2]
    # no robot touches it (clearance counts the robot's body radius)
    assert traj.clearance.min() > 0.05
    sides = {_side_of_obstacle(traj, i, ob) for i in range(3)}
    assert sides == {-1.0, 1.0}
    # the triangle re-forms behind the obstacle
    assert traj.terminated_at is not None
    assert traj.F_robots[-1] < 0.01
    assert traj.F_refs[-1] < 1e-12
    assert traj.F_robots[: len(traj) // 2].max() > 10 * traj.F_robots[-1]  # it was deformed


@pytest.mark.parametrize("name", scenarios.names())
def test_expert_solves_every_scenario(name):
    traj = simulate(name, seed=0)
    assert traj.terminated_at is not None, "leader did not reach the end of its path"
    assert traj.F_refs[-1] < 1e-3
    assert traj.F_robots[-1] < 0.05
    if traj.clearance is not None:
        assert traj.clearance.min() > 0.0
    assert traj.separation.min() > 2 * traj.config.robot_radius


def test_fig1_triangle_forms_from_off_formation_start():
    traj = simulate("triangle", seed=0)
    assert traj.F_robots[0] > 1.0  # starts well off the triangle
    assert traj.F_robots[-1] < 0.01
    side = np.linalg.norm(traj.poses[-1, [0, 1, 2], :2] - traj.poses[-1, [1, 2, 0], :2], axis=1)
    np.testing.assert_allclose(side, 1.0, atol=0.1)


def test_episode_lengths_are_known_without_building_a_config():
    import gymnasium as gym

    for name in scenarios.names():
        assert scenarios.max_cycles(name) == scenarios.get(name).max_cycles
        assert gym.spec(fe.env_id(name)).max_episode_steps == scenarios.max_cycles(name)


def test_importing_the_package_builds_and_compiles_nothing():
    """``import formation_envs`` registers every ID without building a config, so it loads
    no compiled kernel (numba's array registry, loaded by the first kernel, stays out)."""
    import subprocess
    import sys

    code = ("import sys, formation_envs; "
            "print('numba.np.arraymath' in sys.modules, 'numba.np.linalg' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]
