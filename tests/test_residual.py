"""The residual action mode (``ScenarioConfig.action_mode="residual"``): the action is a
bounded correction of Algorithm III.1's controls.

The controls are checked against the independent, world-frame Algorithm III.1 of
``test_expert_oracle`` (which shares no code with the package's expert):
:math:`u = \\mathrm{sat}(u_{III.1} + \\beta\\,\\mathrm{clip}(a)\\odot(v_{max},\\omega_{max}))`.
``test_determinism_views`` runs every view in this mode with the same random actions.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_expert_oracle import F64, oracle_controls, random_states

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.actions import actions_towards
from formation_envs.actors import ExpertPolicy, FunctionPolicy, to_controls
from formation_envs.envs.spaces import decode_actions
from formation_envs.sim import FormationSim


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "square_figure_eight"])
def test_residual_controls_are_the_paper_law_plus_the_scaled_action(name):
    beta = 0.3
    cfg = scenarios.get(name, **F64, action_mode="residual", residual_scale=beta)
    states = random_states(cfg, 10, seed=sum(map(ord, name)))
    base, _, _ = oracle_controls(cfg, *states)
    sim = FormationSim(cfg, num_envs=10, seed=0)
    sim.set_state(*states)
    a = np.random.default_rng(1).uniform(-1.5, 1.5, (10, cfg.m, 2))  # also outside the box
    scale = np.array([cfg.v_max, cfg.omega_max])
    want = np.clip(base + beta * np.clip(a, -1, 1) * scale, -scale, scale)
    got = decode_actions(sim, a)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)
    # the correction is bounded by beta times the limits
    assert np.all(np.abs(got - np.clip(base, -scale, scale)) <= beta * scale + 1e-6)


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle"])
def test_actions_towards_in_residual_mode_is_the_scaled_distance_from_the_paper_law(name):
    beta = 0.3
    cfg = scenarios.get(name, **F64, action_mode="residual", residual_scale=beta)
    states = random_states(cfg, 8, seed=3 + len(name))
    base, _, _ = oracle_controls(cfg, *states)
    sim = FormationSim(cfg, num_envs=8, seed=0)
    sim.set_state(*states)
    obs = sim.observe()
    scale = np.array([cfg.v_max, cfg.omega_max])
    target = base + np.random.default_rng(4).uniform(-0.6, 0.6, base.shape) * beta * scale
    got = actions_towards(target, cfg, obs)
    np.testing.assert_allclose(got, np.clip((target - base) / (beta * scale), -1, 1),
                               rtol=1e-6, atol=1e-9)
    # the paper's own controls are a = 0
    np.testing.assert_allclose(actions_towards(base, cfg, obs), 0.0, atol=1e-6)


def test_zero_residual_is_the_expert_in_the_env():
    cfg = scenarios.get("triangle_obstacle")
    expert = fe.simulate(cfg, "expert", seed=3)
    env = gym.make(fe.env_id("triangle_obstacle"), action_mode="residual")
    env.reset(seed=3)
    poses = [env.unwrapped.sim.pose[0].copy()]
    for _ in range(len(expert.poses) - 1):
        _, _, term, trunc, _ = env.step(np.zeros(2 * cfg.m, dtype=np.float32))
        poses.append(env.unwrapped.sim.pose[0].copy())
        if term or trunc:
            break
    np.testing.assert_array_equal(np.stack(poses), expert.poses)


def test_expert_policy_acts_zero_in_residual_mode_and_stays_the_expert():
    par = fe.parallel_env("triangle", action_mode="residual")
    obs, _ = par.reset(seed=0)
    expert = ExpertPolicy(par)
    actions, _ = expert.predict(obs)
    assert all(np.array_equal(a, np.zeros(2)) for a in actions.values())
    # and the controls it reports are still Algorithm III.1's
    direct = fe.parallel_env("triangle")
    obs_d, _ = direct.reset(seed=0)
    np.testing.assert_array_equal(expert.controls(np.stack(list(obs.values()))),
                                  ExpertPolicy(direct).controls(np.stack(list(obs_d.values()))))


def test_residual_mode_with_noise_uses_the_measured_observation():
    """The base law sees what the robots observe (noisy), as a deployed controller would;
    the env view and the rollout loop agree."""
    kw = {"action_mode": "residual", "noise": {"position": 0.05, "heading": 0.1}}
    rng = np.random.default_rng(4)
    acts = rng.uniform(-1, 1, (40, 3, 2)).astype(np.float32)
    env = gym.make(fe.env_id("triangle"), **kw)
    env.reset(seed=11)
    poses = []
    for a in acts:
        env.step(a.reshape(-1))
        poses.append(env.unwrapped.sim.pose[0].copy())
    it = iter(acts)
    traj = fe.simulate("triangle", policy=FunctionPolicy(lambda obs: next(it)), steps=39,
                       seed=11, **kw)
    np.testing.assert_array_equal(np.stack(poses)[:39], traj.poses[1:])
    # and differs from the same residuals on noise-free measurements
    again = iter(acts)
    clean = fe.simulate("triangle", policy=FunctionPolicy(lambda obs: next(again)), steps=39,
                        seed=11, action_mode="residual")
    assert not np.allclose(clean.poses, traj.poses)


def test_residual_mode_needs_observations():
    cfg = scenarios.get("triangle", action_mode="residual")
    with pytest.raises(ValueError, match="observations"):
        to_controls(np.zeros((3, 2)), cfg)
    with pytest.raises(ValueError, match="observations"):
        to_controls(np.zeros((3, 2)), cfg, np.zeros((2, 30)))


@pytest.mark.parametrize(("key", "value", "message"), [
    ("action_mode", "delta", "action_mode"),
    ("residual_scale", 0.0, r"residual_scale: must lie in \(0, 2\]"),
    ("residual_scale", 2.5, "residual_scale"),
    ("residual_scale", float("nan"), "residual_scale"),
])
def test_bad_action_interface_is_refused(key, value, message):
    with pytest.raises(ValueError, match=message):
        scenarios.get("triangle", **{key: value})
    with pytest.raises(ValueError, match=message):
        fe.parallel_env("triangle", **{key: value})


def test_nonfinite_residuals_are_refused():
    env = fe.parallel_env("triangle", action_mode="residual")
    env.reset(seed=0)
    bad = {a: np.array([np.nan, 0.0], dtype=np.float32) for a in env.agents}
    with pytest.raises(ValueError, match="non-finite"):
        env.step(bad)


def test_a_residual_run_is_evaluated_with_its_action_interface(tmp_path):
    """baselines.evaluate on the default (direct) config reads a residual model's actions as
    residuals: the same episodes as an evaluation on an explicitly residual config."""
    pytest.importorskip("stable_baselines3")
    from baselines import train
    from baselines.evaluate import evaluate

    run = tmp_path / "res"
    assert train.main(["--algo", "ppo", "--hp", "n_steps=32", "--hp", "batch_size=48",
                       "--n-envs", "1", "--timesteps", "64", "--run-dir", str(run),
                       "--set", "max_cycles=20", "--set", "action_mode=residual",
                       "--eval-episodes", "0", "--no-progress"]) == 0
    _, plain, info = evaluate("triangle", str(run), episodes=2, seed=3,
                              overrides={"max_cycles": 20})
    assert info.action_mode == "residual" and plain["policy"]["action_mode"] == "residual"
    _, explicit, _ = evaluate("triangle", str(run), episodes=2, seed=3,
                              overrides={"max_cycles": 20, "action_mode": "residual"})
    assert plain["per_episode"] == explicit["per_episode"]
    # a direct policy leaves the config alone; a residual one switches it
    from baselines.policies import PolicyInfo, policy_config
    cfg = scenarios.get("triangle")
    assert policy_config(cfg, PolicyInfo(spec="x", kind="model")) is cfg
    assert policy_config(cfg, info).action_mode == "residual"
