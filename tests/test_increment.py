"""The action modes that start from the robot's last commanded controls :math:`u_{t-1}`:
``"increment"``, a bounded change,
:math:`u_t = \\mathrm{sat}(u_{t-1} + \\beta\\,\\mathrm{clip}(a)\\odot(v_{max},\\omega_{max}))`,
and ``"lowpass"``, a first-order filter towards the action's controls,
:math:`u_t = \\mathrm{sat}(u_{t-1} + \\beta\\,(\\mathrm{clip}(a)\\odot(v_{max},\\omega_{max}) - u_{t-1}))`.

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
from formation_envs.actions import actions_towards, to_controls
from formation_envs.actors import ExpertPolicy, FunctionPolicy
from formation_envs.envs.spaces import decode_actions
from formation_envs.sim import FormationSim


@pytest.mark.parametrize("mode", ["increment", "lowpass"])
@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "square_figure_eight"])
def test_controls_are_the_last_command_moved_by_the_scaled_action(name, mode):
    beta = 0.3
    cfg = scenarios.get(name, action_mode=mode, residual_scale=beta,
                        observation={"dtype": "float64"})
    sim = FormationSim(cfg, num_envs=6, seed=0)
    sim.reset(seeds=list(range(6)))
    rng = np.random.default_rng(sum(map(ord, name)))
    scale = np.array([cfg.v_max, cfg.omega_max])
    for _ in range(5):  # walk away from the zero controls of the reset first
        sim.step(rng.uniform(-1, 1, (6, cfg.m, 2)) * scale)
    last = sim.controls.copy()
    a = rng.uniform(-1.5, 1.5, (6, cfg.m, 2))  # also outside the box
    target = np.clip(a, -1, 1) * scale
    move = target - last if mode == "lowpass" else target
    want = np.clip(last + beta * move, -scale, scale)
    got = decode_actions(sim, a)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # no command moves by more than beta of the limits (lowpass: of the gap) in one step
    reach = beta * np.abs(target - last) if mode == "lowpass" else beta * scale
    assert np.all(np.abs(got - last) <= reach + 1e-12)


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


def test_the_expert_steers_through_increments_and_the_filter():
    """The expert policy in the increment and lowpass modes acts the step towards Algorithm
    III.1's controls. With increments of 2 or a filter share of 1 every change fits in one
    step, so the episode is the direct expert's. With 0.25 (0.5) the first turns are
    slower (the expert asks for the full turn rate from rest), but it ends where the direct
    expert ends, within a millimetre."""
    direct = fe.simulate("triangle_obstacle", "expert", seed=1000)
    for mode, beta, tol in (("increment", 2.0, 1e-6), ("increment", 0.25, 1e-3),
                            ("lowpass", 1.0, 1e-6), ("lowpass", 0.5, 1e-3)):
        env = fe.parallel_env("triangle_obstacle", action_mode=mode, residual_scale=beta)
        obs, _ = env.reset(seed=1000)
        expert = ExpertPolicy(env)
        poses = [env.sim.pose[0].copy()]
        for _ in range(len(direct.poses) - 1):
            obs, _, terms, truncs, _ = env.step(expert.predict(obs)[0])
            poses.append(env.sim.pose[0].copy())
            if any(terms.values()) or any(truncs.values()):
                break
        assert len(poses) == len(direct.poses)
        whole = tol < 1e-3  # every change fits in one step: the whole episode
        np.testing.assert_allclose(np.stack(poses) if whole else poses[-1],
                                   direct.poses if whole else direct.poses[-1], rtol=0, atol=tol)


def test_lowpass_converges_geometrically_and_damps_an_alternating_action():
    beta = 0.4
    env = fe.parallel_env("triangle", action_mode="lowpass", residual_scale=beta)
    env.reset(seed=0)
    cfg = env.config
    scale = np.array([cfg.v_max, cfg.omega_max])
    target = np.array([0.5, -0.8])
    act = {agent: target.astype(np.float32) for agent in env.agents}
    for k in range(1, 8):  # u_k = (1 - (1 - beta)^k) * target, from 0 after the reset
        env.step(act)
        want = (1.0 - (1.0 - beta) ** k) * np.float32(target).astype(np.float64) * scale
        np.testing.assert_allclose(env.sim.controls[0], np.tile(want, (cfg.m, 1)), atol=1e-6)
    # +-1 every step: the turn rate settles to +-beta / (2 - beta) of the limit
    env.reset(seed=0)
    omega = []
    for k in range(60):
        sign = 1.0 if k % 2 == 0 else -1.0
        env.step({agent: np.array([0.0, sign], dtype=np.float32) for agent in env.agents})
        omega.append(env.sim.controls[0, 0, 1] / cfg.omega_max)
    np.testing.assert_allclose(np.abs(omega[-10:]), beta / (2.0 - beta), rtol=1e-6)


def test_lowpass_of_share_one_is_the_direct_mode():
    acts = np.random.default_rng(5).uniform(-1, 1, (30, 3, 2))
    it_d, it_l = iter(acts), iter(acts)
    direct = fe.simulate("triangle", policy=FunctionPolicy(lambda obs: next(it_d)), steps=29, seed=2)
    low = fe.simulate("triangle", policy=FunctionPolicy(lambda obs: next(it_l)), steps=29, seed=2,
                      action_mode="lowpass", residual_scale=1.0)
    np.testing.assert_allclose(low.poses, direct.poses, rtol=0, atol=1e-9)


def test_increment_mode_needs_observations_of_the_right_shape():
    cfg = scenarios.get("triangle", action_mode="increment")
    with pytest.raises(ValueError, match="last commanded controls"):
        to_controls(np.zeros((3, 2)), cfg)
    with pytest.raises(ValueError, match="observations: expected shape"):
        to_controls(np.zeros((3, 2)), cfg, np.zeros((3, 7)))
    with pytest.raises(ValueError, match="last commanded controls"):
        actions_towards(np.zeros((3, 2)), cfg)


def test_increment_and_lowpass_scales_are_validated():
    for bad in (0.0, -0.1, 2.5, float("nan")):
        with pytest.raises(ValueError, match="residual_scale"):
            fe.parallel_env("triangle", action_mode="increment", residual_scale=bad)
    with pytest.raises(ValueError, match=r"residual_scale: must lie in \(0, 1\] with action_mode='lowpass'"):
        fe.parallel_env("triangle", action_mode="lowpass", residual_scale=1.5)
