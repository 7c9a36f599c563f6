"""The batched simulator: batch consistency, determinism, masked resets, read-outs."""

from __future__ import annotations

import numpy as np
import pytest

from formation_envs import scenarios, simulate
from formation_envs.actors import ExpertPolicy
from formation_envs.rewards import REWARD_TERMS
from formation_envs.sim import FormationSim


def _rollout(sim: FormationSim, steps: int, policy: str = "expert", seed: int = 0):
    rng = np.random.default_rng(seed)
    poses, obs = [], []
    for _ in range(steps):
        if policy == "expert":
            u = ExpertPolicy(sim).controls(sim.observe())
        else:
            u = rng.uniform(-1, 1, size=(sim.num_envs, sim.m, 2)) * sim.config.action_scale
        sim.step(u)
        poses.append(sim.pose.copy())
        obs.append(sim.observe())
    return np.stack(poses, axis=1), np.stack(obs, axis=1)


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "wedge_waypoints"])
def test_batch_equals_envs_stepped_one_by_one(name):
    cfg = scenarios.get(name)
    b = 5
    batched = FormationSim(cfg, num_envs=b, seed=10)
    poses_b, obs_b = _rollout(batched, 80)
    # bit for bit for the triangle; with more robots BLAS may block the formation's
    # matrix product differently for another batch size, leaving ~1e-14 differences
    atol = 0.0 if name.startswith("triangle") else 1e-12
    for i in range(b):
        single = FormationSim(cfg, num_envs=1, seed=10 + i)
        poses_1, obs_1 = _rollout(single, 80)
        np.testing.assert_allclose(poses_b[i], poses_1[0], rtol=0, atol=atol)
        np.testing.assert_allclose(obs_b[i], obs_1[0], rtol=0, atol=atol)


def test_same_seed_same_trajectory_other_seed_other_start():
    a = simulate("triangle", seed=3)
    b = simulate("triangle", seed=3)
    c = simulate("triangle", seed=4)
    for key, arr in a.arrays().items():
        np.testing.assert_array_equal(arr, b.arrays()[key], err_msg=key)
    assert not np.allclose(a.poses[0], c.poses[0])


def test_masked_reset_touches_only_the_masked_envs():
    cfg = scenarios.get("triangle")
    sim = FormationSim(cfg, num_envs=4, seed=0)
    for _ in range(20):
        sim.step(ExpertPolicy(sim).controls(sim.observe()))
    before = sim.pose.copy(), sim.s0.copy(), sim.observe()
    mask = np.array([False, True, False, True])
    sim.reset(mask=mask, seeds=[100, None])
    np.testing.assert_array_equal(sim.pose[~mask], before[0][~mask])
    np.testing.assert_array_equal(sim.observe()[~mask], before[2][~mask])
    assert np.all(sim.s0[mask] == 0) and np.all(sim.steps[mask] == 0)
    fresh = FormationSim(cfg, num_envs=1, seed=100)
    np.testing.assert_array_equal(sim.pose[1], fresh.pose[0])
    # a reset env then evolves exactly like a fresh one
    u = ExpertPolicy(sim).controls(sim.observe())
    sim.step(u)
    fresh.step(u[1:2])
    np.testing.assert_allclose(sim.pose[1], fresh.pose[0], atol=1e-12, rtol=0)


def test_references_start_on_the_robots_and_step_counts():
    sim = FormationSim(scenarios.get("line_sine"), num_envs=2, seed=0)
    np.testing.assert_allclose(sim.metrics()["rho"], 0.0, atol=1e-15)
    np.testing.assert_allclose(sim.refs_world, sim.pose[..., :2], atol=1e-15)
    result = sim.step(ExpertPolicy(sim).controls(sim.observe()))
    assert np.all(sim.steps == 1)
    assert result.reward.shape == (2, 4)
    assert tuple(result.terms) == REWARD_TERMS
    np.testing.assert_allclose(result.reward, sum(result.terms.values()))
    assert np.all(result.terms["progress"] > 0.5)


def test_truncation_at_max_cycles_and_termination_at_path_end():
    sim = FormationSim(scenarios.get("triangle", max_cycles=5), num_envs=1, seed=0)
    flags = [sim.step(ExpertPolicy(sim).controls(sim.observe())) for _ in range(5)]
    assert not any(f.truncated[0] for f in flags[:4]) and flags[-1].truncated[0]
    traj = simulate("triangle", steps=None)
    assert traj.terminated_at is not None
    assert traj.leader_s[-1] == pytest.approx(traj.config.path.length)


def test_leader_waits_at_the_end_of_its_path():
    traj = simulate("triangle_obstacle", steps=500)
    end = traj.config.path.length
    assert traj.leader_s.max() == end
    np.testing.assert_allclose(traj.leader[-1], traj.config.path.evaluate(np.array([end]))[0][0])


def _example_iv1(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Example IV.1 written from the paper (docs/method.md §3.3): F of the equilateral
    triangle of side 1 centred on the leader, and its gradient, for x (B, 3, 2)."""
    f = np.zeros(x.shape[0])
    g = np.zeros_like(x)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        r = x[:, i] - x[:, j]
        e = (r * r).sum(axis=1) - 1.0
        f += e * e
        g[:, i] += 4.0 * e[:, None] * r
        g[:, j] -= 4.0 * e[:, None] * r
    for i in range(3):
        e = (x[:, i] * x[:, i]).sum(axis=1) - 1.0 / 3.0
        f += e * e
        g[:, i] += 4.0 * e[:, None] * x[:, i]
    return f, g


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("overrides", [{}, {"dt": 0.5, "gains": {"c": 8.0}}])
def test_derived_formation_value_is_that_of_the_stored_references(precision, overrides):
    """The step reuses the descent safeguard's F and ∇F of the new references for the
    derived state when storing did not round them: after every step (random controls;
    a huge time step that makes the safeguard refine or hold) the derived F and ∇F are
    Example IV.1's at the stored references, and equal a fresh evaluation bit for bit."""
    cfg = scenarios.get("triangle", precision=precision, **overrides)
    sim = FormationSim(cfg, num_envs=6, seed=3)
    rng = np.random.default_rng(0)
    levels = set()
    for _ in range(40):
        result = sim.step(rng.uniform(-1, 1, (6, 3, 2)) * cfg.action_scale)
        levels.update(result.refinements.tolist())
        xt = sim.xt.astype(np.float64)
        d = sim.derived
        f_paper, g_paper = _example_iv1(xt)
        np.testing.assert_allclose(d.F_refs, f_paper, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(d.grad, g_paper, rtol=1e-12, atol=1e-13)
        f_fresh, g_fresh = cfg.formation.value_and_gradient(xt)
        np.testing.assert_array_equal(d.F_refs, f_fresh)
        np.testing.assert_array_equal(d.grad, g_fresh)
    if overrides:
        assert max(levels) > 0  # the safeguard refined steps
