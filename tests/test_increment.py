"""The increment action mode (``ScenarioConfig.action_mode="increment"``): the action is a
bounded change of the robot's last commanded controls,
:math:`u_t = \\mathrm{sat}(u_{t-1} + \\beta\\,\\mathrm{clip}(a)\\odot(v_{max},\\omega_{max}))`.

The oracle for :math:`u_{t-1}` is the simulator's own record of the saturated commands
(``sim.controls``), not the observation the mapping reads; the ramp and hold tests check
the law from the limits alone. ``test_determinism_views`` and ``test_lean_views`` run the
views in this mode too.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.actions import to_controls, to_increments
from formation_envs.actors import ExpertPolicy
from formation_envs.envs.spaces import decode_actions
from formation_envs.sim import FormationSim


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "square_figure_eight"])
def test_increment_controls_are_the_last_command_plus_the_scaled_action(name):
    beta = 0.3
    cfg = scenarios.get(name, action_mode="increment", residual_scale=beta,
                        observation={"dtype": "float64"})
    sim = FormationSim(cfg, num_envs=6, seed=0)
    sim.reset(seeds=list(range(6)))
    rng = np.random.default_rng(sum(map(ord, name)))
    scale = np.array([cfg.v_max, cfg.omega_max])
    for _ in range(5):  # walk away from the zero controls of the reset first
        sim.step(rng.uniform(-1, 1, (6, cfg.m, 2)) * scale)
    last = sim.controls.copy()
    a = rng.uniform(-1.5, 1.5, (6, cfg.m, 2))  # also outside the box
    want = np.clip(last + beta * np.clip(a, -1, 1) * scale, -scale, scale)
    got = decode_actions(sim, a)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # no command moves by more than beta of the limits in one step
    assert np.all(np.abs(got - last) <= beta * scale + 1e-12)


def test_zero_increments_hold_and_full_ones_ramp_at_beta_per_step():
    beta = 0.25
    env = fe.parallel_env("triangle", action_mode="increment", residual_scale=beta)
    env.reset(seed=0)
    cfg = env.config
    up = {agent: np.array([1.0, -1.0], dtype=np.float32) for agent in env.agents}
    for k in range(1, 7):  # from 0 after the reset, beta of the limits per step, then the limit
        env.step(up)
        want = min(k * beta, 1.0) * np.array([cfg.v_max, -cfg.omega_max])
        np.testing.assert_allclose(env.sim.controls[0], np.tile(want, (cfg.m, 1)), atol=1e-12)
    held = env.sim.controls.copy()
    zero = {agent: np.zeros(2, dtype=np.float32) for agent in env.agents}
    for _ in range(3):
        env.step(zero)
        np.testing.assert_array_equal(env.sim.controls, held)


def test_reset_starts_the_increments_from_zero_controls():
    env = gym.make(fe.env_id("triangle"), action_mode="increment", residual_scale=0.5)
    env.reset(seed=1)
    m = env.unwrapped.config.m
    env.step(np.ones(2 * m, dtype=np.float32))
    env.reset(seed=2)
    env.step(np.full(2 * m, 0.5, dtype=np.float32))
    cfg = env.unwrapped.config
    np.testing.assert_allclose(env.unwrapped.sim.controls[0],
                               np.tile([0.25 * cfg.v_max, 0.25 * cfg.omega_max], (m, 1)),
                               atol=1e-7)


def test_the_expert_steers_through_increments():
    """The expert policy in the increment mode acts the change towards Algorithm III.1's
    controls. With beta = 2 every change fits in one step, so the episode is the direct
    expert's. At 0.25 the first turns are slower (the expert asks for the full turn rate
    from rest), but it ends where the direct expert ends, within a millimetre: the expert
    rarely turns faster than a quarter of the limit per step."""
    direct = fe.simulate("triangle_obstacle", "expert", seed=1000)
    for beta, tol in ((2.0, 1e-6), (0.25, 1e-3)):
        env = fe.parallel_env("triangle_obstacle", action_mode="increment", residual_scale=beta)
        obs, _ = env.reset(seed=1000)
        expert = ExpertPolicy(env)
        poses = [env.sim.pose[0].copy()]
        for _ in range(len(direct.poses) - 1):
            obs, _, terms, truncs, _ = env.step(expert.predict(obs)[0])
            poses.append(env.sim.pose[0].copy())
            if any(terms.values()) or any(truncs.values()):
                break
        assert len(poses) == len(direct.poses)
        got = np.stack(poses) if beta == 2.0 else poses[-1]
        np.testing.assert_allclose(got, direct.poses if beta == 2.0 else direct.poses[-1],
                                   rtol=0, atol=tol)


def test_increment_mode_needs_observations_of_the_right_shape():
    cfg = scenarios.get("triangle", action_mode="increment")
    with pytest.raises(ValueError, match="last commanded controls"):
        to_controls(np.zeros((3, 2)), cfg)
    with pytest.raises(ValueError, match="observations: expected shape"):
        to_controls(np.zeros((3, 2)), cfg, np.zeros((3, 7)))
    with pytest.raises(ValueError, match="action_mode: to_increments needs 'increment'"):
        to_increments(np.zeros((3, 2)), scenarios.get("triangle"), np.zeros((3, 30)))


def test_increment_scale_is_validated():
    for bad in (0.0, -0.1, 2.5, float("nan")):
        with pytest.raises(ValueError, match="residual_scale"):
            fe.parallel_env("triangle", action_mode="increment", residual_scale=bad)
