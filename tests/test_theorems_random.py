r"""The paper's theorems on random configurations (hypothesis).

``tests/test_theorems.py`` checks Theorems II.1 and III.1 on the shipped
scenarios; here the formation (random rigid point sets, m = 2..6), the leader's
path (every kind in the path library, random parameters), the gains and the
time step are drawn at random.

The quantities checked are computed here, not read from the package: F from the
formula of docs/method.md §3.2 written out below (its agreement with the package's F
is itself a test), its gradient by a finite difference of that formula, and the
tracking errors from the poses, the references and ``config.path.evaluate``.

Example counts follow ``FORMATION_HYPOTHESIS_EXAMPLES`` (default 60, as in
``test_properties.py``): Theorem II.1 runs half that many examples, Theorem
III.1 (a 14-26 s closed loop each) a sixth. The ``slow`` variants run ten times
as many.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from formation_envs import formations as fm
from formation_envs import paths
from formation_envs.actors import ExpertPolicy
from formation_envs.config import Gains, ScenarioConfig
from formation_envs.coordination import DESCENT_RTOL
from formation_envs.sim import FormationSim

EXAMPLES = int(os.environ.get("FORMATION_HYPOTHESIS_EXAMPLES", "60"))


def _settings(n: int):
    return settings(max_examples=max(1, n), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# ------------------------------------------------------------------------------------------
# F of docs/method.md §3.2, written out
# ------------------------------------------------------------------------------------------


def formation_value(form: fm.RigidFormation, x: np.ndarray) -> np.ndarray:
    r""":math:`F(\tilde x) = \sum_i\sum_{j\ne i}\frac{\tau_{ij}}{2}(\lVert\tilde x_i-\tilde x_j\rVert^2
    - d_{ij}^2)^2 + \sum_i\frac{\tau_i}{2}(\lVert\tilde x_i\rVert^2-d_i^2)^2` for ``x (B, m, 2)``."""
    d, w = np.asarray(form.distances), np.asarray(form.weights)
    dl, wl = np.asarray(form.leader_distances), np.asarray(form.leader_weights)
    m = d.shape[0]
    out = np.zeros(x.shape[0])
    for i in range(m):
        for j in range(m):
            if j != i:
                e = np.sum((x[:, i] - x[:, j]) ** 2, axis=-1) - d[i, j] ** 2
                out += 0.5 * w[i, j] * e**2
        q = np.sum(x[:, i] ** 2, axis=-1) - dl[i] ** 2
        out += 0.5 * wl[i] * q**2
    return out


def formation_gradient(form: fm.RigidFormation, x: np.ndarray, h: float = 1e-2) -> np.ndarray:
    """``(B, m, 2)`` gradient of :func:`formation_value` by the 5-point central difference
    (exact but for rounding: F is a quartic polynomial and the stencil's error is h^4 F^(5))."""
    g = np.zeros_like(x)
    for i in range(x.shape[1]):
        for c in range(2):
            f = []
            for j in (-2, -1, 1, 2):
                y = x.copy()
                y[:, i, c] += j * h
                f.append(formation_value(form, y))
            g[:, i, c] = (f[0] - 8.0 * f[1] + 8.0 * f[2] - f[3]) / (12.0 * h)
    return g


# ------------------------------------------------------------------------------------------
# Strategies
# ------------------------------------------------------------------------------------------

coord = st.floats(-1.2, 1.2)


@st.composite
def shapes(draw, rigid_only: bool = False) -> np.ndarray:
    """``(m, 2)`` leader-frame points of a random formation, m in 2..6.

    Rejected (``assume``): two points closer than 0.3 m (robots of the formation
    would touch, and the rigid form's weights, normalised by the stiffness, would
    be set by a near-zero edge); with ``rigid_only``, near-collinear point sets
    (second singular value of the centred points below 0.15 of the first). A
    collinear framework is infinitesimally flexible: F's Hessian at the shape
    then has a zero eigenvalue besides the rotation, the references approach
    the shape only algebraically (F ~ t^-1 instead of e^-t), and no transient of
    a finite run is "after the transient".
    """
    m = draw(st.integers(2, 6))
    pts = np.array(draw(st.lists(st.tuples(coord, coord), min_size=m, max_size=m)))
    gaps = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + 10.0 * np.eye(m)
    assume(gaps.min() >= 0.3)
    if rigid_only and m >= 3:
        sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        assume(sv[1] >= 0.15 * sv[0])
    # the leader anywhere between the centroid and the frame's origin
    return pts - draw(st.floats(0.0, 1.0)) * pts.mean(axis=0)


@st.composite
def path_of_length(draw, need: float) -> paths.Path:
    """A random path of every kind in the library, at least ``need`` metres long."""
    kind = draw(st.sampled_from(["straight", "sine", "circle", "lemniscate", "waypoints"]))
    heading = draw(st.floats(-math.pi, math.pi))
    if kind == "straight":
        return paths.StraightPath(length=need, heading=heading)
    if kind == "sine":  # length is measured along the axis, the arc is longer
        return paths.SinePath(amplitude=draw(st.floats(0.0, 1.0)),
                              wavelength=draw(st.floats(3.0, 10.0)), length=need, heading=heading)
    if kind == "circle":
        radius = draw(st.floats(1.5, 5.0))
        return paths.CirclePath(radius=radius, laps=need / (2 * math.pi * radius),
                                clockwise=draw(st.booleans()))
    if kind == "lemniscate":  # ||p0'|| >= a / sqrt(2): 2 pi laps a / sqrt(2) metres at least
        size = draw(st.floats(1.5, 4.0))
        return paths.LemniscatePath(size=size, laps=need * math.sqrt(2) / (2 * math.pi * size),
                                    heading=heading)
    points, total = [(0.0, 0.0)], 0.0
    while total < need:
        dx, dy = draw(st.floats(1.0, 2.0)), draw(st.floats(-1.0, 1.0))
        points.append((points[-1][0] + dx, points[-1][1] + dy))
        total += math.hypot(dx, dy)
    return paths.WaypointPath(waypoints=tuple(points))


def start_poses(draw, pts: np.ndarray, path: paths.Path) -> tuple:
    """Off-formation start as the shipped scenarios: the shape spread by 1.0..1.4, turned,
    jittered by 0.1 m, around the path's start; headings along the path's tangent +-0.5."""
    p0, dp0 = path.evaluate(np.zeros(1), order=1)[:2]
    turn = draw(st.floats(-math.pi, math.pi))
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    jitter = np.array(draw(st.lists(st.floats(-0.1, 0.1), min_size=2 * len(pts),
                                    max_size=2 * len(pts)))).reshape(-1, 2)
    xy = draw(st.floats(1.0, 1.4)) * pts @ rot.T + p0[0] + jitter
    heading = math.atan2(dp0[0, 1], dp0[0, 0])
    phi = heading + np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=len(pts),
                                           max_size=len(pts))))
    return tuple(map(tuple, np.column_stack([xy, phi])))


# ------------------------------------------------------------------------------------------
# F itself
# ------------------------------------------------------------------------------------------


@_settings(EXAMPLES // 2)
@given(pts=shapes(), data=st.data())
def test_package_formation_function_is_method_section_2(pts, data):
    """The package's F is the paper's rigid-body F (weights as stored), zero on the shape."""
    form = fm.rigid_with_stiffness(pts)
    noise = np.array(data.draw(st.lists(st.floats(-0.8, 0.8), min_size=8 * len(pts),
                                        max_size=8 * len(pts)))).reshape(4, -1, 2)
    x = pts[None] * np.array([1.0, 0.7, 1.3, 1.0])[:, None, None] + noise
    np.testing.assert_allclose(form.value(x), formation_value(form, x), rtol=1e-12, atol=1e-14)
    assert formation_value(form, pts[None])[0] < 1e-20 * (1 + formation_value(form, x).max())


# ------------------------------------------------------------------------------------------
# Theorem II.1
# ------------------------------------------------------------------------------------------


@st.composite
def descent_case(draw):
    """A random formation, path, gains, time step and limits, a random state far from
    the formation (references of the shape scaled by 0.3..2, turned, plus 0.3 m noise),
    and random controls for 40 steps (beyond the limits half of the time: clipped)."""
    pts = draw(shapes())
    path = draw(path_of_length(draw(st.floats(2.0, 10.0))))
    dt = draw(st.floats(0.01, 0.2))
    unlimited = draw(st.booleans())
    gamma = draw(st.floats(0.5, 1.9 / dt if unlimited else 20.0))
    gains = Gains(gamma=gamma, k=draw(st.floats(0.5, 8.0)), c=draw(st.floats(0.1, 3.0)),
                  alpha=draw(st.floats(0.1, 3.0)), c0=draw(st.floats(0.05, 1.0)),
                  alpha0=draw(st.floats(0.1, 3.0)), eps=draw(st.floats(0.01, 0.3)))
    cfg = ScenarioConfig(
        name="random", formation=fm.rigid_with_stiffness(pts), path=path,
        initial_poses=start_poses(draw, pts, path), gains=gains, dt=dt,
        substeps=draw(st.integers(1, 3)),
        v_max=math.inf if unlimited else draw(st.floats(0.2, 4.0)),
        omega_max=math.inf if unlimited else draw(st.floats(0.5, 8.0)), max_cycles=10**6,
    )
    seed = draw(st.integers(0, 2**32 - 1))
    return cfg, pts, seed


@_settings(EXAMPLES // 2)
@given(case=descent_case())
def test_theorem_ii1_formation_error_never_increases_under_any_controls(case):
    cfg, pts, seed = case
    rng = np.random.default_rng(seed)
    m = cfg.m
    s0 = rng.uniform(0.0, cfg.path.length, 1)
    p0 = cfg.path.evaluate(s0, order=0)[0]
    turn = rng.uniform(-np.pi, np.pi)
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    xt = (rng.uniform(0.3, 2.0) * pts @ rot.T + rng.normal(0.0, 0.3, (m, 2)))[None]
    pose = np.concatenate([p0[:, None] + rng.uniform(-3, 3, (1, m, 2)),
                           rng.uniform(-np.pi, np.pi, (1, m, 1))], axis=-1)
    sim = FormationSim(cfg, num_envs=1, seed=0)
    sim.set_state(pose, xt, s0)
    scale = (np.array([cfg.v_max, cfg.omega_max]) if math.isfinite(cfg.v_max)
             else np.array([3.0, 6.0]))
    F = [formation_value(cfg.formation, sim.xt)[0]]
    held = 0
    for _ in range(40):
        u = rng.uniform(-1.0, 1.0, (1, m, 2)) * scale * rng.choice([1.0, 3.0])
        result = sim.step(u)
        held += int(result.refinements[0] < 0)
        F.append(formation_value(cfg.formation, sim.xt)[0])
    F = np.array(F)
    increase = np.diff(F) - DESCENT_RTOL * (1.0 + F[:-1])
    assert increase.max() <= 0.0, f"F increased by {np.diff(F).max():.3e} (F = {F})"
    if held < 40 and F[0] > 1e-6:
        assert F[-1] < F[0]  # and it really descends (it is not merely held)


# ------------------------------------------------------------------------------------------
# Theorem III.1
# ------------------------------------------------------------------------------------------

#: Tail over which the bound is checked [s].
TAIL = 4.0


@st.composite
def tracking_case(draw):
    """A random formation and path with the unsaturated expert (v_max = omega_max = inf).

    gamma * dt <= 0.5 (the paper's law is continuous-time; the zero-order-hold loop
    v = gamma rho is stable for gamma dt < 2 and close to the continuous one well
    below). The transient lasts 8 s + 10 / min(k, gamma): the heading error decays
    like e^(-k t), the tracking error like e^(-gamma t), both to < e^-10; the
    references have by then settled onto the formation. The path is long enough
    that the leader (speed <= c0) still moves at the end, so the c0 term of the
    bound is in play throughout the tail.
    """
    pts = draw(shapes(rigid_only=True))
    gamma, k = draw(st.floats(1.0, 10.0)), draw(st.floats(1.0, 6.0))
    dt = 0.05 if gamma * 0.05 <= 0.5 else 0.02
    gains = Gains(gamma=gamma, k=k, c=draw(st.floats(0.2, 2.0)), alpha=draw(st.floats(0.2, 3.0)),
                  c0=draw(st.floats(0.1, 0.5)), alpha0=draw(st.floats(0.2, 3.0)),
                  eps=draw(st.floats(0.01, 0.2)))
    transient = 8.0 + 10.0 / min(k, gamma)
    duration = transient + TAIL
    path = draw(path_of_length(1.0 + 1.1 * gains.c0 * duration))
    cfg = ScenarioConfig(
        name="random", formation=fm.rigid_with_stiffness(pts), path=path,
        initial_poses=start_poses(draw, pts, path), gains=gains, dt=dt,
        v_max=math.inf, omega_max=math.inf, max_cycles=10**6,
    )
    return cfg, transient


def _tail_ratio(cfg: ScenarioConfig, transient: float) -> np.ndarray:
    """Run the expert; per robot, the tail's max rho_i over (c0 + c M_i) / gamma."""
    sim = FormationSim(cfg, num_envs=1, seed=0)
    steps = round((transient + TAIL) / cfg.dt)
    poses, xt, s0 = [sim.pose[0].copy()], [sim.xt[0].copy()], [sim.s0[0]]
    for _ in range(steps):
        sim.step(ExpertPolicy(sim).controls(sim.observe()))
        poses.append(sim.pose[0].copy())
        xt.append(sim.xt[0].copy())
        s0.append(sim.s0[0])
    poses, xt, s0 = np.array(poses), np.array(xt), np.array(s0)
    assert s0[-1] < cfg.path.length  # the leader still moves
    tail = np.arange(steps + 1) * cfg.dt >= transient
    p0 = cfg.path.evaluate(s0[tail], order=0)[0]
    rho = np.linalg.norm(p0[:, None] + xt[tail] - poses[tail, :, :2], axis=-1)
    M = np.linalg.norm(formation_gradient(cfg.formation, xt[tail]), axis=-1).max(axis=0)
    g = cfg.gains
    return rho.max(axis=0) / ((g.c0 + g.c * M) / g.gamma)


def _check_bound(case) -> None:
    cfg, transient = case
    ratio = _tail_ratio(cfg, transient)
    # the ultimate bound of Theorem III.1, rho_i <= (c0 + c M_i) / gamma, with no slack:
    # the leader runs at c0 exp(-alpha0 rho0) < c0, which is the margin (measured: the
    # largest ratio over 400 draws was 0.995, with alpha0 * rho0 ~ 0.005)
    assert ratio.max() <= 1.0, f"tail rho / bound = {ratio}"
    assert ratio.min() > 0.0


@_settings(EXAMPLES // 6)
@given(case=tracking_case())
def test_theorem_iii1_ultimate_bound_on_random_formations(case):
    _check_bound(case)


@pytest.mark.slow
@_settings(10 * EXAMPLES // 6)
@given(case=tracking_case())
def test_theorem_iii1_ultimate_bound_on_random_formations_long(case):
    _check_bound(case)


@pytest.mark.slow
@_settings(10 * EXAMPLES // 2)
@given(case=descent_case())
def test_theorem_ii1_on_random_formations_long(case):
    test_theorem_ii1_formation_error_never_increases_under_any_controls.hypothesis.inner_test(
        case=case)
