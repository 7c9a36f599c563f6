"""The paper's results as tests: Theorem II.1 (F non-increasing, -> 0), Theorem III.1
(ultimate bound on rho, ~1/gamma, heading error decays at rate k), the epsilon blend."""

from __future__ import annotations

import numpy as np
import pytest

from formation_envs import scenarios, simulate
from formation_envs.coordination import DESCENT_RTOL
from formation_envs.expert import blended_bearing_rate, smoothstep

UNSATURATED = {"v_max": np.inf, "omega_max": np.inf}


def _non_increasing(F: np.ndarray) -> bool:
    return bool(np.all(np.diff(F) <= DESCENT_RTOL * (1.0 + F[:-1])))


@pytest.mark.parametrize("name,final", [
    ("triangle", 1e-12), ("octagon_circle", 1e-10), ("wedge_waypoints", 1e-9),
    ("square_figure_eight", 1e-20), ("grid_nine", 1e-9), ("line_sine", 1e-3),
])
def test_theorem_ii1_formation_error_descends_to_zero(name, final):
    for seed in (0, 1):
        traj = simulate(name, seed=seed)
        assert _non_increasing(traj.F_refs)
        # RK4 alone descends: the safeguard never had to refine a step
        assert traj.refinements == 0
        assert traj.F_refs[-1] < final * max(1.0, traj.F_refs[0])
        assert traj.F_refs[-1] < 1e-3 * traj.F_refs[0]


def test_theorem_ii1_holds_for_any_tracking_error():
    # even a robot that does not move at all (rho grows) leaves F non-increasing
    traj = simulate("triangle", policy="zero", steps=300)
    assert traj.rho[-1].min() > 0.5
    assert _non_increasing(traj.F_refs)
    assert traj.F_refs[-1] < 1e-3 * traj.F_refs[0]


def test_descent_safeguard_keeps_theorem_ii1_under_a_huge_time_step():
    cfg = scenarios.get("octagon_circle", dt=0.5, gains={"c": 8.0})
    traj = simulate(cfg, steps=40)
    assert traj.refinements > 0  # plain RK4 would be unstable here
    assert _non_increasing(traj.F_refs)


def _steady_rho(gamma: float, dt: float) -> tuple[np.ndarray, float, float]:
    traj = simulate("triangle", seed=0, steps=int(14 / dt), dt=dt, max_cycles=10**6,
                    gains={"gamma": gamma}, **UNSATURATED)
    g = traj.config.gains
    window = slice(int(8 / dt), None)  # after the transient, while the leader still moves
    assert np.all(traj.leader_s[window] < traj.config.path.length)
    M = traj.grad_norm[window].max()
    return traj.rho[window], (g.c0 + g.c * M) / gamma, M


@pytest.mark.parametrize("gamma", [2.0, 5.0, 10.0])
def test_theorem_iii1_ultimate_bound(gamma):
    rho, bound, _ = _steady_rho(gamma, dt=0.05)
    assert rho.max() <= bound
    # the bound is nearly tight: the leader only slows by exp(-alpha0 * rho0)
    assert rho.max() > 0.6 * bound


def test_theorem_iii1_bound_is_not_an_artefact_of_the_time_step():
    # the discretisation effect on the steady tracking error, quantified: < 1e-3 relative
    coarse, _, _ = _steady_rho(5.0, dt=0.05)
    fine, _, _ = _steady_rho(5.0, dt=0.01)
    assert abs(coarse.max() - fine.max()) < 1e-3 * fine.max()


def test_theorem_iii1_tracking_error_shrinks_like_one_over_gamma():
    tails = {g: _steady_rho(g, 0.05)[0].max() for g in (2.0, 5.0, 10.0)}
    products = np.array([g * r for g, r in tails.items()])
    assert tails[2.0] > tails[5.0] > tails[10.0]
    assert products.max() / products.min() < 1.5
    # sharper: rho* solves rho = c0 exp(-alpha0 * m * rho) / gamma (reference speed ~ c0 e^-a0 rho0)
    c0 = scenarios.get("triangle").gains.c0
    for g, r in tails.items():
        assert r == pytest.approx(c0 * np.exp(-3 * r) / g, rel=0.05)


def test_theorem_iii1_heading_error_decays_with_rate_k():
    k = 2.0
    cfg = scenarios.get(
        "triangle", dt=0.005, gains={"gamma": 1.0, "k": k, "eps": 1e-3}, init_heading_noise=0.0,
        initial_poses=[(0.5, 0.3, 2.0), (-0.4, 0.3, -1.5), (0.0, -0.6, 2.5)], **UNSATURATED,
    )
    traj = simulate(cfg, steps=600)
    t, err = traj.t, np.abs(traj.heading_error)
    for i in range(3):
        window = (t > 0.2) & (t < 2.5) & (traj.rho[:, i] > cfg.gains.eps)
        assert window.sum() > 300
        slope = np.polyfit(t[window], np.log(err[window, i]), 1)[0]
        assert slope == pytest.approx(-k, rel=0.03)


def test_epsilon_blend_is_continuous_at_eps_and_defined_at_zero():
    eps = 0.05
    rng = np.random.default_rng(0)
    direction = rng.normal(size=(50, 2))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    rel_vel, ref_vel, ref_acc = (rng.normal(size=(50, 2)) for _ in range(3))
    out = blended_bearing_rate(eps * (1 - 1e-10) * direction, rel_vel, ref_vel, ref_acc, eps)
    inside = blended_bearing_rate(eps * (1 + 1e-10) * direction, rel_vel, ref_vel, ref_acc, eps)
    np.testing.assert_allclose(out, inside, atol=1e-6)
    at_zero = blended_bearing_rate(np.zeros((50, 2)), rel_vel, ref_vel, ref_acc, eps)
    cross = ref_vel[:, 0] * ref_acc[:, 1] - ref_vel[:, 1] * ref_acc[:, 0]
    phi_dot_r = cross / np.sum(ref_vel**2, axis=1)
    np.testing.assert_allclose(at_zero, phi_dot_r, rtol=1e-12)
    # far from the reference it is exactly the bearing rate
    far = blended_bearing_rate(3 * direction, rel_vel, ref_vel, ref_acc, eps)
    bearing_rate = (direction[:, 0] * rel_vel[:, 1] - direction[:, 1] * rel_vel[:, 0]) / 3.0
    np.testing.assert_allclose(far, bearing_rate, rtol=1e-12)
    # the blend weights are the paper's cubic
    x = np.linspace(0, 1, 11)
    e3 = 1.0
    rho = x * e3
    np.testing.assert_allclose(smoothstep(x), (-2 * rho**3 + 3 * e3 * rho**2) / e3**3)
    np.testing.assert_allclose(1 - smoothstep(x),
                               (-2 * (e3 - rho) ** 3 + 3 * e3 * (e3 - rho) ** 2) / e3**3)
