"""Robustness: singular points, extreme parameters, bad actions, pickling, subprocess vector
envs, global RNGs, saved artefacts."""

from __future__ import annotations

import pickle
import random

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe
from formation_envs import scenarios, simulate
from formation_envs.actors import ExpertPolicy
from formation_envs.expert import ExpertParams, expert_controls
from formation_envs.rollout import load_trajectory_arrays
from formation_envs.sim import FormationSim


def _finite(traj):
    for name, arr in traj.arrays().items():
        assert np.all(np.isfinite(arr)), name


# -- singular points ---------------------------------------------------------------------------

def test_robot_exactly_on_its_reference_and_at_rest():
    # at reset rho = 0 exactly and the reference may be at rest (c0 tiny): defined, finite
    sim = FormationSim(scenarios.get("triangle", gains={"c0": 1e-12}), seed=0)
    assert np.all(sim.metrics()["rho"] == 0.0)
    u = ExpertPolicy(sim).controls(sim.observe())
    assert np.all(np.isfinite(u))
    sim.step(u)
    assert np.all(np.isfinite(sim.observe()))


def test_coincident_robots():
    # All robots on the leader: x~ = 0 is a critical point of the rigid F (every gradient
    # term vanishes), so the references stay put; F stays finite and constant.
    at_leader = scenarios.get("triangle", initial_poses=[(0.0, 0.0, 0.0)] * 3,
                              init_position_noise=0.0)
    traj = simulate(at_leader, steps=200)
    _finite(traj)
    assert traj.separation[0].max() == 0.0
    assert np.all(np.diff(traj.F_refs) <= 1e-12 * (1 + traj.F_refs[:-1]))
    assert traj.F_refs[-1] == pytest.approx(traj.F_refs[0])
    # Coincident elsewhere is a saddle: rounding (or the default start noise) breaks the
    # symmetry and the triangle forms.
    for noise in (0.0, 0.05):
        cfg = scenarios.get("triangle", initial_poses=[(-0.5, 0.3, 0.0)] * 3,
                            init_position_noise=noise)
        traj = simulate(cfg, steps=400)
        _finite(traj)
        assert np.all(np.diff(traj.F_refs) <= 1e-12 * (1 + traj.F_refs[:-1]))
        assert traj.F_refs[-1] < 1e-4


def test_robot_on_an_obstacle_centre():
    # the start check refuses this config, so put the robot there by hand
    sim = FormationSim(scenarios.get("triangle_obstacle"), seed=0)
    sim.pose[0, 0, :2] = sim.obstacles[0, :2]
    sim.set_state(sim.pose, sim.xt, sim.s0, sim.controls)  # recompute what depends on it
    obs = sim.observe()
    u = ExpertPolicy(sim).controls(obs)
    assert np.all(np.isfinite(u)) and np.all(np.abs(u[..., 1]) <= sim.config.omega_max)
    feats = sim.layout.unpack(obs)
    assert feats["obstacle_present"][0, 0, 0] == 1.0
    # with unlimited turn rate the avoidance weight is floored, so still finite
    params = ExpertParams.from_config(scenarios.get("triangle_obstacle", omega_max=np.inf))
    assert np.all(np.isfinite(expert_controls(feats, params)))


@pytest.mark.parametrize("overrides", [
    {"gains": {"gamma": 1e4, "k": 1e4}},                     # huge gains, saturated
    {"gains": {"c": 1e3, "alpha": 1e3, "alpha0": 1e3}},      # huge reference gains
    {"gains": {"c0": 1e3}},                                  # a leader that runs off at once
    {"dt": 1e-5},                                            # tiny time step
    {"dt": 2.0},                                             # huge time step
    {"dt": 0.5, "v_max": np.inf, "omega_max": np.inf, "gains": {"gamma": 3.9, "k": 50.0}},
    {"path": {"amplitude": 50.0}},                           # violent path curvature
])
def test_extreme_parameters_stay_finite(overrides):
    traj = simulate("triangle", steps=150, **overrides)
    _finite(traj)
    assert np.all(np.diff(traj.F_refs) <= 1e-12 * (1 + traj.F_refs[:-1]))


def test_unstable_unsaturated_gain_is_refused():
    with pytest.raises(ValueError, match="gains.gamma: with unlimited v_max"):
        scenarios.get("triangle", dt=0.5, v_max=np.inf, gains={"gamma": 5.0})


def test_overflowing_state_raises_instead_of_spreading_nan():
    sim = FormationSim(scenarios.get("triangle", v_max=np.inf, omega_max=np.inf), seed=0)
    # the rewards are bounded, so it is the poses that overflow: straight ahead at 1e308 m/s
    # reaches inf after about 36 steps of 0.05 s
    u = np.zeros((1, 3, 2))
    u[..., 0] = 1e308
    with pytest.raises(FloatingPointError, match="env 0: the state overflowed"):
        for _ in range(100):
            sim.step(u)


# -- actions -----------------------------------------------------------------------------------

def test_nan_actions_can_be_replaced_and_counted():
    env = fe.parallel_env("triangle", invalid_actions="zero")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"robot_0": np.array([np.nan, np.inf]),
                                  "robot_1": np.array([0.5, 0.0]), "robot_2": np.zeros(2)})
    assert infos["robot_0"]["invalid_actions"] == 2
    assert env.sim.controls[0, 0].tolist() == [0.0, 0.0]
    genv = gym.make("FormationEnvs/Triangle-v1")
    genv.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        genv.step(np.array([np.nan] + [0.0] * 5, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        genv.step(np.zeros(5, dtype=np.float32))


def test_out_of_range_actions_are_clipped():
    env = fe.parallel_env("triangle")
    env.reset(seed=0)
    env.step({a: np.array([7.0, -9.0]) for a in env.agents})
    np.testing.assert_allclose(env.sim.controls[0], [[2.0, -4.0]] * 3)


# -- determinism, pickling, subprocesses ---------------------------------------------------------

def test_reset_seed_never_touches_global_rngs():
    np.random.seed(123)  # noqa: NPY002 - the legacy global RNG is what must stay untouched
    random.seed(123)
    state_np, state_py = np.random.get_state()[1].copy(), random.getstate()  # noqa: NPY002
    for make in (lambda: fe.parallel_env("triangle"), lambda: gym.make("FormationEnvs/Triangle-v1"),
                 lambda: gym.make_vec("FormationEnvs/Triangle-v1", num_envs=3)):
        env = make()
        env.reset(seed=5)
        env.reset()
    simulate("triangle", steps=5, seed=1, policy="random")
    np.testing.assert_array_equal(np.random.get_state()[1], state_np)  # noqa: NPY002
    assert random.getstate() == state_py


def test_pickled_env_continues_identically():
    env = fe.parallel_env("wedge_waypoints", render_mode="rgb_array")
    env.reset(seed=2)
    env.render()
    act = {a: np.array([0.6, -0.2]) for a in env.agents}
    for _ in range(10):
        env.step(act)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = env.step(act)
        b = clone.step(act)
        for x, y in zip(a[0].values(), b[0].values(), strict=True):
            np.testing.assert_array_equal(x, y)
    assert clone.render().shape == env.render().shape


def test_sb3_subproc_vec_env():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    # the "module:ID" form imports formation_envs inside the spawned workers
    fns = [lambda: gym.make("formation_envs:FormationEnvs/Triangle-v1") for _ in range(2)]
    sub, dummy = SubprocVecEnv(fns, start_method="spawn"), DummyVecEnv(fns)
    try:
        sub.seed(3)
        dummy.seed(3)
        np.testing.assert_array_equal(sub.reset(), dummy.reset())
        a = np.full((2, 6), 0.3, dtype=np.float32)
        for _ in range(5):
            o1, r1, *_ = sub.step(a)
            o2, r2, *_ = dummy.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)  # DummyVecEnv stores float32 rewards
    finally:
        sub.close()


def test_gymnasium_async_vector_env():
    envs = gym.make_vec("FormationEnvs/Triangle-v1", num_envs=2, vectorization_mode="async")
    batched = gym.make_vec("FormationEnvs/Triangle-v1", num_envs=2)
    try:
        o1, _ = envs.reset(seed=4)
        o2, _ = batched.reset(seed=4)
        np.testing.assert_array_equal(o1, o2)
        a = np.full((2, 6), -0.4, dtype=np.float32)
        for _ in range(5):
            o1, r1, *_ = envs.step(a)
            o2, r2, *_ = batched.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-12)
    finally:
        envs.close()


# -- saved artefacts ---------------------------------------------------------------------------

def test_trajectory_files_round_trip_and_refuse_bad_files(tmp_path):
    traj = simulate("triangle_obstacle", steps=30)
    path = tmp_path / "traj.npz"
    traj.save(path)
    back = load_trajectory_arrays(path)
    for key, arr in traj.arrays().items():
        np.testing.assert_array_equal(back[key], arr)
    assert str(back["scenario"]) == "triangle_obstacle"
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        load_trajectory_arrays(truncated)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ValueError, match="not a formation-envs trajectory"):
        load_trajectory_arrays(other)
    future = tmp_path / "future.npz"
    np.savez(future, format_version=np.array(99))
    with pytest.raises(ValueError, match="version 99"):
        load_trajectory_arrays(future)
    with pytest.raises(ValueError, match="no such file"):
        load_trajectory_arrays(tmp_path / "missing.npz")
    assert not list(tmp_path.glob("*.tmp*"))  # atomic writes leave no temp files
