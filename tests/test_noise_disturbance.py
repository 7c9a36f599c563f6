"""Measurement/actuation noise and the drift disturbance: statistics against their
definitions, kinematics against closed forms, Theorem III.1's bound extended to the drift
on random configurations, determinism across views, and validation."""

from __future__ import annotations

import math
import os

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formation_envs as fe
from formation_envs import formations as fm
from formation_envs import paths, scenarios, simulate
from formation_envs.actors import ExpertPolicy
from formation_envs.config import Gains, ScenarioConfig
from formation_envs.sim import make_sim

EXAMPLES = int(os.environ.get("FORMATION_HYPOTHESIS_EXAMPLES", "6"))


def test_defaults_have_no_noise_and_no_drift():
    for name in scenarios.names():
        cfg = scenarios.get(name)
        assert cfg.disturbance == (0.0, 0.0) and not cfg.noise.measurement
        assert not cfg.noise.actuation
    sim = make_sim(scenarios.get("triangle"), num_envs=2, seed=0)
    sim.step(ExpertPolicy(sim).controls(sim.observe()))
    np.testing.assert_array_equal(sim.applied, sim.controls)
    assert not sim.measurement_noise.any()


def test_drift_moves_a_robot_at_rest_by_d_dt():
    d = (0.07, -0.04)
    cfg = scenarios.get("triangle", disturbance=d)
    sim = make_sim(cfg, num_envs=1, seed=0)
    start = sim.pose.copy()
    for k in range(1, 11):
        sim.step(np.zeros((1, 3, 2)))
        np.testing.assert_allclose(sim.pose[..., :2] - start[..., :2],
                                   np.broadcast_to(k * cfg.dt * np.asarray(d), (1, 3, 2)),
                                   atol=1e-12)
        np.testing.assert_array_equal(sim.pose[..., 2], start[..., 2])


def test_drift_adds_to_the_exact_arc():
    d = np.array([-0.1, 0.2])
    cfg = scenarios.get("triangle", disturbance=tuple(d))
    sim = make_sim(cfg, num_envs=1, seed=3)
    u = np.array([[[0.8, 1.5], [0.3, -2.0], [1.0, 0.0]]])
    x, y, phi = (sim.pose[0, :, k].copy() for k in range(3))
    sim.step(u)
    v, w, h = u[0, :, 0], u[0, :, 1], cfg.dt
    with np.errstate(divide="ignore", invalid="ignore"):  # the closed form, w = 0 apart
        xe = np.where(w != 0, x + v / w * (np.sin(phi + w * h) - np.sin(phi)),
                      x + v * h * np.cos(phi))
        ye = np.where(w != 0, y - v / w * (np.cos(phi + w * h) - np.cos(phi)),
                      y + v * h * np.sin(phi))
    np.testing.assert_allclose(sim.pose[0, :, 0], xe + d[0] * h, atol=1e-12)
    np.testing.assert_allclose(sim.pose[0, :, 1], ye + d[1] * h, atol=1e-12)


def test_actuation_noise_has_the_configured_statistics_and_drives_the_robots():
    sigma_v, sigma_w = 0.1, 0.2
    cfg = scenarios.get("triangle", noise={"speed": sigma_v, "turn_rate": sigma_w},
                        v_max=np.inf, omega_max=np.inf)
    sim = make_sim(cfg, num_envs=50, seed=0)
    errors = []
    for _ in range(40):
        phi = sim.pose[..., 2].copy()
        u = np.full((50, 3, 2), 0.2)
        sim.step(u)
        errors.append(sim.applied - sim.controls)
        np.testing.assert_array_equal(sim.controls, u)  # observed: what was commanded
        # the heading turned by the applied, noisy turn rate
        turned = np.angle(np.exp(1j * (sim.pose[..., 2] - phi)))
        np.testing.assert_allclose(turned, sim.applied[..., 1] * cfg.dt, atol=1e-12)
    e = np.concatenate(errors).reshape(-1, 2)  # 6000 samples per component
    n = e.shape[0]
    for k, sigma in enumerate((sigma_v, sigma_w)):
        assert abs(e[:, k].mean()) < 4 * sigma / math.sqrt(n)
        assert abs(e[:, k].std() / sigma - 1.0) < 0.05  # 4.3 standard errors at n = 6000


def _twin_observations(noise: dict, n: int = 400):
    """Observations of ``n`` states with and without measurement noise (same states)."""
    clean = make_sim(scenarios.get("triangle_obstacle", observation={"dtype": "float64"}),
                     num_envs=n, seed=0)
    noisy = make_sim(scenarios.get("triangle_obstacle", observation={"dtype": "float64"},
                                   noise=noise), num_envs=n, seed=0)
    np.testing.assert_array_equal(clean.pose, noisy.pose)  # the noise changes no state
    return clean.layout, clean.observe(), noisy.observe(), noisy


def test_position_noise_perturbs_every_relative_vector_as_measured():
    sigma = 0.05
    layout, clean, noisy, sim = _twin_observations({"position": sigma})
    c, z = layout.unpack(clean), layout.unpack(noisy)
    n = sim.measurement_noise[..., :2]  # world-frame errors of every robot's position
    phi = sim.pose[..., 2]
    rot = np.stack([np.stack([np.cos(phi), np.sin(phi)], -1),
                    np.stack([-np.sin(phi), np.cos(phi)], -1)], -2)  # R(-phi)
    body = lambda w: np.einsum("bmij,bmj->bmi", rot, w)  # noqa: E731
    # own reference and the leader are seen from the measured position x_i + n_i
    np.testing.assert_allclose(z["ref_pos"] - c["ref_pos"], body(-n), atol=1e-12)
    np.testing.assert_allclose(z["leader_pos"] - c["leader_pos"], body(-n), atol=1e-12)
    # a neighbour is seen at its measured position: the error is n_j - n_i (ring order)
    nb = np.roll(n, -1, axis=1) - n
    np.testing.assert_allclose(z["neighbors"][:, :, 0] - c["neighbors"][:, :, 0], body(nb),
                               atol=1e-12)
    # and the draws have the configured spread
    assert abs(n.std() / sigma - 1.0) < 0.05
    np.testing.assert_array_equal(z["ref_vel"], c["ref_vel"])  # velocities are not measured


def test_heading_noise_rotates_the_observation_and_keeps_lengths():
    sigma = 0.1
    layout, clean, noisy, sim = _twin_observations({"heading": sigma})
    c, z = layout.unpack(clean), layout.unpack(noisy)
    np.testing.assert_allclose(np.linalg.norm(z["leader_pos"], axis=-1),
                               np.linalg.norm(c["leader_pos"], axis=-1), rtol=1e-12)
    ang = lambda v: np.arctan2(v[..., 1], v[..., 0])  # noqa: E731
    turned = np.angle(np.exp(1j * (ang(z["leader_pos"]) - ang(c["leader_pos"]))))
    np.testing.assert_allclose(turned, -sim.measurement_noise[..., 2], atol=1e-9)
    assert abs(sim.measurement_noise[..., 2].std() / sigma - 1.0) < 0.08


def test_the_expert_runs_on_noisy_observations():
    cfg = scenarios.get("triangle", noise={"position": 0.02, "heading": 0.05})
    a = make_sim(cfg, num_envs=1, seed=0)
    b = make_sim(scenarios.get("triangle"), num_envs=1, seed=0)
    assert not np.allclose(ExpertPolicy(a).controls(a.observe()), ExpertPolicy(b).controls(b.observe()))
    traj = simulate(cfg, seed=0)
    assert traj.leader_s[-1] >= cfg.path.length  # still finishes


def _drift_config(seed: int) -> ScenarioConfig:
    """A random, unsaturated configuration none of the shipped scenarios uses."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 6))
    pts = fm.regular_polygon(m, rng.uniform(0.6, 1.4)) if m > 2 else fm.line(2, 1.0)
    pts = pts + rng.uniform(-0.1, 0.1, pts.shape)
    path = paths.SinePath(amplitude=rng.uniform(0, 0.8), wavelength=rng.uniform(5, 10),
                          length=8.0, heading=rng.uniform(-np.pi, np.pi))
    ang, mag = rng.uniform(-np.pi, np.pi), rng.uniform(0.02, 0.3)
    start = np.column_stack([pts + rng.uniform(-0.3, 0.3, pts.shape),
                             rng.uniform(-np.pi, np.pi, m)])
    return ScenarioConfig(
        name="random_drift", formation=fm.rigid_with_stiffness(pts), path=path,
        initial_poses=tuple(map(tuple, start)),
        gains=Gains(gamma=rng.uniform(2, 8), k=rng.uniform(1.5, 4), c0=rng.uniform(0.1, 0.4)),
        dt=0.02, v_max=np.inf, omega_max=np.inf, max_cycles=10**6,
        disturbance=(mag * math.cos(ang), mag * math.sin(ang)),
    )


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1))
def test_theorem_iii1_bound_with_drift(seed):
    # rho_tail <= (c0 + c M + |d|) / gamma: the reference moves at most c0 + c M, the drift
    # adds |d| to the robot's velocity error, and the speed law closes the gap at rate gamma
    cfg = _drift_config(seed)
    g, dt = cfg.gains, cfg.dt
    traj = simulate(cfg, steps=int(20 / dt), seed=0)
    tail = slice(int(10 / dt), None)  # after the transient, while the leader still moves
    assert np.all(traj.leader_s[tail] < cfg.path.length)
    M = traj.grad_norm[tail].max()
    bound = (g.c0 + g.c * M + math.hypot(*cfg.disturbance)) / g.gamma
    assert traj.rho[tail].max() <= bound


def _episodes(view: str, cfg_name: str, seed: int, acts: np.ndarray, **overrides):
    """Observations of the first episodes of one view, split by episode."""
    m = scenarios.get(cfg_name).m
    episodes: list[list[np.ndarray]] = [[]]
    if view in ("gym", "parallel"):
        env = (gym.make(fe.env_id(cfg_name), **overrides) if view == "gym"
               else fe.parallel_env(cfg_name, **overrides))
        obs, _ = env.reset(seed=seed)
        flat = (lambda o: np.asarray(o)) if view == "gym" else (
            lambda o: np.concatenate([o[a] for a in env.possible_agents]))
        episodes[-1].append(flat(obs))
        for a in acts:
            act = a.reshape(-1) if view == "gym" else dict(zip(env.possible_agents, a,
                                                               strict=True))
            obs, _, term, trunc, _ = env.step(act)
            episodes[-1].append(flat(obs))
            done = (term or trunc) if view == "gym" else all(trunc.values()) or all(term.values())
            if done:
                obs, _ = env.reset()
                episodes.append([flat(obs)])
        return episodes
    if view == "vector":
        env = gym.make_vec(fe.env_id(cfg_name), num_envs=2, **overrides)
        obs, _ = env.reset(seed=seed - 1)  # copy 1 gets seed
        episodes[-1].append(obs[1])
        pending, k = False, 0
        while k < len(acts):
            if pending:  # NEXT_STEP autoreset: this step (its action ignored) starts anew
                obs, _, term, trunc, _ = env.step(np.zeros((2, 2 * m)))
                episodes.append([obs[1]])
            else:
                obs, _, term, trunc, _ = env.step(np.stack([np.zeros(2 * m),
                                                            acts[k].reshape(-1)]))
                episodes[-1].append(obs[1])
                k += 1
            pending = bool(term[1] or trunc[1])
        return episodes
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    env = FormationSB3VecEnv(cfg_name, num_envs=1, seed=seed, **overrides)
    obs = env.reset()
    episodes[-1].append(obs.reshape(-1))
    for a in acts:
        obs, _, dones, infos = env.step(a)
        if dones[0]:
            episodes[-1].append(np.concatenate([infos[i]["terminal_observation"]
                                                for i in range(m)]))
            episodes.append([obs.reshape(-1)])
        else:
            episodes[-1].append(obs.reshape(-1))
    return episodes


def test_noise_is_the_same_in_every_view():
    name, seed = "triangle_obstacle", 5
    noise = {"position": 0.02, "heading": 0.05, "speed": 0.05, "turn_rate": 0.1}
    overrides = {"noise": noise, "max_cycles": 15, "disturbance": (0.02, 0.01)}
    acts = np.random.default_rng(1).uniform(-1, 1, (40, 3, 2)).astype(np.float32)
    pytest.importorskip("stable_baselines3")
    ref = _episodes("gym", name, seed, acts, **overrides)
    assert len(ref) >= 3  # the comparison crosses episode boundaries (and resets)
    for view in ("parallel", "vector", "sb3"):
        got = _episodes(view, name, seed, acts, **overrides)
        # each view consumes the same actions; episode boundaries shift them identically
        for k in range(2):
            np.testing.assert_array_equal(np.stack(got[k]), np.stack(ref[k]), err_msg=view)
    # and the noise really acts: a noise-free run differs
    clean = _episodes("gym", name, seed, acts, max_cycles=15)
    assert not np.array_equal(np.stack(clean[0]), np.stack(ref[0]))


@pytest.mark.parametrize("overrides,field", [
    ({"noise": {"position": -0.1}}, "noise.position"),
    ({"noise": {"turn_rate": float("nan")}}, "noise.turn_rate"),
    ({"noise": {"sped": 0.1}}, "noise.sped"),
    ({"disturbance": (float("inf"), 0.0)}, "disturbance"),
    ({"disturbance": (0.1, 0.2, 0.3)}, "disturbance"),
    ({"disturbance": (20.0, 0.0)}, "disturbance"),
])
def test_bad_noise_and_drift_are_refused(overrides, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        scenarios.get("triangle", **overrides)


@pytest.mark.parametrize("seed", [0, 7, 2**63 + 11])
def test_compiled_normals_are_numpy_s_stream(seed):
    """The simulator's noise comes from each env's generator through its C bit generator
    (``jit.standard_normal``, a port of numpy's ziggurat): 500,000 draws equal
    ``Generator.standard_normal`` bit for bit (the base layer's tail, beyond 3.65, and
    the wedges included), and the generator is left where numpy's own draws leave it."""
    from formation_envs import jit
    from formation_envs.sim import _normals

    ours, numpy_s = np.random.default_rng(seed), np.random.default_rng(seed)
    sigma = np.array([1.0, 0.5, 3.0, 2.0, 0.25])
    out = np.zeros((2, 50_000, 5))
    # two envs sharing one generator draw in turn, as numpy would
    _normals(np.array([jit.bitgen_address(ours)] * 2), sigma, out)
    expected = numpy_s.standard_normal((2, 50_000, 5)) * sigma
    assert np.array_equal(out, expected)
    assert np.abs(expected / sigma).max() > 3.65  # the tail was drawn
    assert ours.random() == numpy_s.random()


def test_measurement_noise_is_each_env_s_own_generator_s():
    """``sim.measurement_noise`` after a step: each env's ``rng.standard_normal((m, 5))``
    times the sigmas (position, position, heading; speed and turn rate act on the controls),
    drawn from copies of the envs' generators taken before the step."""
    import copy

    cfg = scenarios.get("triangle", split="test")
    sim = make_sim(cfg, num_envs=5)
    sim.reset(seeds=[3, 1, 4, 1, 5])
    before = [copy.deepcopy(r) for r in sim.rngs]
    sim.step(np.zeros((5, cfg.m, 2)))
    nc = cfg.noise
    sigma = np.array([nc.position, nc.position, nc.heading, nc.speed, nc.turn_rate])
    for b, rng in enumerate(before):
        assert np.array_equal(sim.measurement_noise[b], (rng.standard_normal((cfg.m, 5))
                                                         * sigma)[:, :3])
