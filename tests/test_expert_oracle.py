r"""An independent oracle for Algorithm III.1 (paper, Section III; docs/method.md §7, §8).

The package computes the expert from body-frame observations
(:mod:`formation_envs.expert`), with the reference's velocity and acceleration
from analytic derivatives (:mod:`formation_envs.coordination`). The oracle here
shares none of that code. It works in the world frame, straight from the paper:

* reference position :math:`x_d = p_0(s_0) + \tilde x_d` (``config.path.evaluate``);
* reference velocity :math:`\dot x_d = p_0'(s_0)\,\dot s_0 + d\tilde x_d/dt` with
  :math:`\dot s_0 = c_0 e^{-\alpha_0\rho_0}/\lVert p_0'\rVert` (0 once the leader is at
  the path's end) and :math:`d\tilde x_d/dt = -c\,e^{-\alpha\rho_i}\nabla_iF`, where
  :math:`\nabla F` is a finite difference of ``config.formation.value`` (never the
  package's gradient);
* reference acceleration :math:`\ddot x_d`: a central difference *in time* of
  :math:`\dot x_d` along the flow in which the leader and the references follow
  their ODE (integrated here with RK4) and each robot drives the exact unicycle
  arc of its last controls, the definition coordination.py documents;
* Algorithm III.1 with the ε blend and the avoidance term, in scalar Python.

The package documents three conventions the paper leaves open; the oracle
matches them: :math:`\dot\varphi_r = (\dot x_d\times\ddot x_d)/\max(\lVert\dot x_d\rVert,
u_\epsilon)^2` with ``REF_SPEED_EPS``; the avoidance weight uses
:math:`\max(d, d_{min})` with ``OBSTACLE_D_MIN``, active for a centre distance
:math:`d <` radius + activation; at :math:`\rho = 0`, :math:`\Delta\varphi = 0`.

The paper's bearing rate uses the robot's *applied* speed,
:math:`\Delta\dot x = \dot x_d - v(\cos\varphi, \sin\varphi)`, so with saturated speeds the
oracle uses the saturated :math:`v` there (``bearing_speed="commanded"`` gives the
unsaturated :math:`\gamma\rho\cos\Delta\varphi`, the package's law before issue 10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.config import ScenarioConfig
from formation_envs.expert import OBSTACLE_D_MIN, REF_SPEED_EPS
from formation_envs.procedural import draw_task
from formation_envs.sim import FormationSim

# ------------------------------------------------------------------------------------------
# The oracle
# ------------------------------------------------------------------------------------------

#: Spatial step of the gradient's 5-point central difference [m]. The stencil
#: (f(-2h) - 8 f(-h) + 8 f(h) - f(2h)) / 12h has truncation error -h^4 f^(5) / 30,
#: which is zero for the formations used here: the rigid form is a quartic and the
#: offset form a quadratic polynomial in the coordinates. Only rounding is left,
#: ~1e-16 * |F terms| / h, i.e. ~1e-14 relative, so h can be large.
GRAD_STEP = 1e-2
#: Time step of the acceleration's central difference [s], at most. The stiffest
#: time scale of the reference flow is 1 / (c * largest Hessian eigenvalue of F)
#: ~ 1 / (1 * 50) s here, so 1e-4 s resolves it (Richardson's O(h^3) remainder is then
#: ~(50 h)^3 ~ 1e-7 relative). It is shrunk further to 1e-3 of the shortest time
#: ``rho_i / |d(x_id - x_i)/dt|`` in which a tracking error could reach 0 (where
#: rho_i = |x_id - x_i| has a kink).
TIME_STEP = 1e-4


def wrap(a: float) -> float:
    """An angle [rad] wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def fd_gradient(formation, xt: np.ndarray) -> np.ndarray:
    """:math:`\\nabla F` ``(B, m, 2)`` by the 5-point central difference of ``formation.value``."""
    b, m, _ = xt.shape
    h = GRAD_STEP
    weights = {-2: 1.0, -1: -8.0, 1: 8.0, 2: -1.0}
    probes = []
    for i in range(m):
        for c in range(2):
            for j in weights:
                x = xt.copy()
                x[:, i, c] += j * h
                probes.append(x)
    values = formation.value(np.concatenate(probes)).reshape(m, 2, len(weights), b)
    coef = np.array(list(weights.values())) / (12.0 * h)
    return np.einsum("ickb,k->bic", values, coef)


def arc_positions(pose: np.ndarray, controls: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Robot positions ``(B, m, 2)`` after driving ``controls`` for ``tau (B,)`` seconds (any sign).

    The exact arc of the unicycle: a chord of length ``v tau sinc(w tau / 2)`` in
    the direction ``phi + w tau / 2``.
    """
    v, w = controls[..., 0], controls[..., 1]
    t = tau[:, None]
    half = 0.5 * w * t
    chord = v * t * np.sinc(half / np.pi)  # numpy's sinc is sin(pi x) / (pi x)
    direction = pose[..., 2] + half
    return pose[..., :2] + chord[..., None] * np.stack([np.cos(direction), np.sin(direction)], -1)


def coordination_rates(cfg: ScenarioConfig, s0, xt, xy):
    """``(ds0/dt (B,), dxt/dt (B, m, 2), world reference velocity (B, m, 2))``, Section II."""
    g = cfg.gains
    p0, dp0 = cfg.path.evaluate(s0, order=1)[:2]
    rho = np.linalg.norm(p0[:, None] + xt - xy, axis=-1)
    moving = s0 < cfg.path.length  # the leader stops at the path's end
    s0_dot = np.where(moving, g.c0 * np.exp(-g.alpha0 * rho.sum(axis=1))
                      / np.linalg.norm(dp0, axis=-1), 0.0)
    xt_dot = -g.c * np.exp(-g.alpha * rho)[..., None] * fd_gradient(cfg.formation, xt)
    return s0_dot, xt_dot, dp0[:, None] * s0_dot[:, None, None] + xt_dot


def reference_velocity_after(cfg, s0, xt, pose, controls, tau, substeps=2):
    """:math:`\\dot x_d` after flowing ``tau (B,)`` s: RK4 for (s0, xt), exact arcs for the robots."""
    h = tau / substeps
    hs, hx = h, h[:, None, None]
    for j in range(substeps):
        t0 = j * h
        k1 = coordination_rates(cfg, s0, xt, arc_positions(pose, controls, t0))
        mid = arc_positions(pose, controls, t0 + 0.5 * h)
        k2 = coordination_rates(cfg, s0 + 0.5 * hs * k1[0], xt + 0.5 * hx * k1[1], mid)
        k3 = coordination_rates(cfg, s0 + 0.5 * hs * k2[0], xt + 0.5 * hx * k2[1], mid)
        k4 = coordination_rates(cfg, s0 + hs * k3[0], xt + hx * k3[1],
                                arc_positions(pose, controls, t0 + h))
        s0 = s0 + hs / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        xt = xt + hx / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return coordination_rates(cfg, s0, xt, arc_positions(pose, controls, tau))[2]


def reference_kinematics(cfg, s0, xt, pose, controls):
    """World reference positions, velocities and accelerations, each ``(B, m, 2)``.

    The acceleration is the central difference ``D(h) = (xd'(h) - xd'(-h)) / 2h``,
    Richardson-extrapolated over h, h/2, h/4 to remove its h and h^2 terms. Both
    exist: where a robot sits exactly on its reference, ``rho_i(t) = |t| |d(x_id - x_i)/dt|
    + ...`` is not smooth, ``D(h)`` then has every power of ``h`` and tends to the
    symmetric derivative, i.e. to the value with ``d rho_i / dt = 0`` (the package's
    documented convention there).
    """
    p0 = cfg.path.evaluate(s0, order=0)[0]
    ref = p0[:, None] + xt
    vel = coordination_rates(cfg, s0, xt, pose[..., :2])[2]
    delta = ref - pose[..., :2]
    rho = np.linalg.norm(delta, axis=-1)
    heading = np.stack([np.cos(pose[..., 2]), np.sin(pose[..., 2])], -1)
    rel_speed = np.linalg.norm(vel - controls[..., :1] * heading, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(rho > 0, rho / rel_speed, np.inf)
    h = np.minimum(TIME_STEP, 1e-3 * reach.min(axis=1))

    def central(step):
        plus = reference_velocity_after(cfg, s0, xt, pose, controls, step)
        minus = reference_velocity_after(cfg, s0, xt, pose, controls, -step)
        return (plus - minus) / (2.0 * step[:, None, None])

    d1, d2, d4 = central(h), central(h / 2), central(h / 4)
    r1, r2 = 2 * d2 - d1, 2 * d4 - d2  # h terms gone
    acc = (4 * r2 - r1) / 3  # h^2 terms gone
    assert np.all(np.isfinite(acc))
    return ref, vel, acc


@dataclass(frozen=True)
class LawParams:
    """Gains and limits of Algorithm III.1 (gamma, k [1/s], eps [m], obstacle activation
    distance [m] and gain kappa [m^2/s], v_max [m/s], omega_max [rad/s])."""

    gamma: float
    k: float
    eps: float
    activation: float
    kappa: float
    v_max: float
    omega_max: float

    @classmethod
    def of(cls, cfg: ScenarioConfig) -> LawParams:
        g = cfg.gains
        return cls(g.gamma, g.k, g.eps, cfg.obstacle_activation, cfg.obstacle_gain,
                   cfg.v_max, cfg.omega_max)


def clip(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))


def algorithm_iii1(pose, ref, ref_vel, ref_acc, obstacles, p: LawParams,
                   bearing_speed: str = "applied") -> tuple[float, float]:
    """Algorithm III.1 with reactive obstacle avoidance for one unicycle, world frame.

    Args:
        pose: (x [m], y [m], phi [rad]).
        ref, ref_vel, ref_acc: The reference's world position [m], velocity [m/s]
            and acceleration [m/s^2].
        obstacles: ``(x, y, radius)`` triples [m].
        p: Gains and limits.
        bearing_speed: Robot speed in the bearing rate: ``"applied"`` (the paper's, the
            saturated v) or ``"commanded"`` (gamma rho cos(dphi) before saturation).

    Returns:
        The applied (saturated) controls (v [m/s], omega [rad/s]).
    """
    x, y, phi = (float(a) for a in pose)
    dx, dy = float(ref[0]) - x, float(ref[1]) - y
    rho = math.hypot(dx, dy)
    dphi = 0.0 if rho == 0.0 else wrap(math.atan2(dy, dx) - phi)
    commanded = p.gamma * rho * math.cos(dphi)
    v = clip(commanded, p.v_max)  # the applied speed
    # bearing rate of the reference seen from the robot moving at its applied speed
    own = v if bearing_speed == "applied" else commanded
    ddx = float(ref_vel[0]) - own * math.cos(phi)
    ddy = float(ref_vel[1]) - own * math.sin(phi)
    ux, uy, ax, ay = (float(a) for a in (*ref_vel, *ref_acc))
    phi_dot_r = (ux * ay - uy * ax) / max(ux * ux + uy * uy, REF_SPEED_EPS**2)
    eps = p.eps
    if rho == 0.0:
        phi_dot_a = phi_dot_r
    else:
        phi_dot_d = (dx * ddy - dy * ddx) / rho**2
        if rho > eps:
            phi_dot_a = phi_dot_d
        else:  # docs/method.md §7.4, the paper's cubic blend written out
            phi_dot_a = (phi_dot_d * (-2 * rho**3 + 3 * eps * rho**2)
                         + phi_dot_r * (-2 * (eps - rho) ** 3 + 3 * eps * (eps - rho) ** 2)) / eps**3
    avoid = 0.0
    for ox, oy, radius in obstacles:
        d = math.hypot(ox - x, oy - y)
        if d < radius + p.activation:
            # pointing away from the obstacle; on its centre the package's convention: -pi
            away = -math.pi if d == 0.0 else wrap(math.pi + math.atan2(oy - y, ox - x) - phi)
            avoid += p.kappa / max(d, OBSTACLE_D_MIN) ** 2 * away
    omega = p.k * dphi + phi_dot_a + avoid
    return v, clip(omega, p.omega_max)


def oracle_controls(cfg, pose, xt, s0, controls, bearing_speed="applied"):
    """Controls ``(B, m, 2)`` and the world reference kinematics, from the oracle alone."""
    ref, vel, acc = reference_kinematics(cfg, s0, xt, pose, controls)
    p = LawParams.of(cfg)
    out = np.empty((*pose.shape[:2], 2))
    for b in range(pose.shape[0]):
        for i in range(pose.shape[1]):
            out[b, i] = algorithm_iii1(pose[b, i], ref[b, i], vel[b, i], acc[b, i],
                                       cfg.obstacles, p, bearing_speed)
    return out, vel, acc


# ------------------------------------------------------------------------------------------
# Random states
# ------------------------------------------------------------------------------------------


def _exactly_on_reference(p0: np.ndarray, xt_i: np.ndarray) -> bool:
    """Whether ``x = p0 + xt_i`` gives rho = 0 exactly both ways the difference is formed."""
    x = p0 + xt_i
    return bool(np.all((xt_i - x) + p0 == 0.0) and np.all((p0 + xt_i) - x == 0.0))


def formation_points(formation) -> np.ndarray:
    """Leader-frame points ``(m, 2)`` of the desired shape, from the formation's public fields.

    Offsets: the offsets. Rigid form: classical multidimensional scaling of the
    distance matrix of the robots and the leader, translated to put the leader at
    the origin (checked: it reproduces every specified distance).
    """
    if hasattr(formation, "offsets"):
        return np.asarray(formation.offsets, dtype=np.float64)
    m = formation.m
    d = np.zeros((m + 1, m + 1))
    d[:m, :m] = formation.distances
    d[:m, m] = d[m, :m] = formation.leader_distances
    j = np.eye(m + 1) - 1.0 / (m + 1)
    w, vec = np.linalg.eigh(-0.5 * j @ d**2 @ j)
    pts = vec[:, -2:] * np.sqrt(np.maximum(w[-2:], 0.0))
    pts = pts[:m] - pts[m]
    got = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    np.testing.assert_allclose(got, np.asarray(formation.distances), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=1), formation.leader_distances, atol=1e-9)
    return pts


def random_states(cfg: ScenarioConfig, n: int, seed: int, *, rho_max: float = 1.5,
                  at_end: bool = True, zero_heading: str = "forward"):
    """``n`` random states ``(pose, xt, s0, controls)`` with every kind of robot.

    Each robot is, at random: exactly on its reference (rho = 0), inside the eps
    ball (rho / eps in [0.05, 1)), or outside it (rho in (eps, rho_max]). The
    references lie near the desired shape (turned at random when F is
    rotation-free, scaled by 0.9..1.1, plus 0.05 m noise), so reference velocities
    and accelerations stay well inside the observation's clip range. When the
    scenario has obstacles, in every other state the leader is placed where one
    robot's reference passes an obstacle, and that robot within the obstacle's
    activation distance (sometimes inside the obstacle). The last state has the
    leader at the path's end (``at_end``). Draws close to a discontinuity of the
    law (bearing error near +-pi, an obstacle's activation boundary) are redrawn.

    Args:
        zero_heading: Headings of the robots with rho = 0: ``"forward"``
            (cos(phi) > 0), ``"backward"`` (cos(phi) < 0) or ``"any"``.
    """
    rng = np.random.default_rng(seed)
    m, g, L = cfg.m, cfg.gains, cfg.path.length
    obstacles = np.asarray(cfg.obstacles).reshape(-1, 3)
    shape = formation_points(cfg.formation)
    limits = [cfg.v_max if math.isfinite(cfg.v_max) else 2.0,
              cfg.omega_max if math.isfinite(cfg.omega_max) else 4.0]
    grid = np.linspace(0.0, 0.9 * L, 2001)
    p_grid = cfg.path.evaluate(grid, order=0)[0]
    pose, xt = np.zeros((n, m, 3)), np.zeros((n, m, 2))
    s0 = rng.uniform(0.0, 0.9 * L, n)
    for b in range(n):
        turn = rng.uniform(-np.pi, np.pi) if hasattr(cfg.formation, "distances") else 0.0
        rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
        base = shape @ rot.T * rng.uniform(0.9, 1.1) + rng.normal(0.0, 0.05, (m, 2))
        near = None
        if len(obstacles) and b % 2 == 1:  # robot `near` meets obstacle k
            near, k = int(rng.integers(m)), int(rng.integers(len(obstacles)))
            gap = np.linalg.norm(p_grid + base[near] - obstacles[k, :2], axis=1)
            s0[b] = grid[int(np.argmin(gap))]
        if at_end and b == n - 1:
            s0[b] = L
        p0 = cfg.path.evaluate(s0[b : b + 1], order=0)[0][0]
        for i in range(m):
            while True:
                kind = "obstacle" if i == near else rng.choice(["zero", "inside", "outside"])
                phi = rng.uniform(-np.pi, np.pi)
                xt_i = base[i]
                if kind == "obstacle":
                    ox, oy, radius = obstacles[k]
                    d = rng.uniform(0.3 * radius, radius + cfg.obstacle_activation)
                    a = rng.uniform(-np.pi, np.pi)
                    robot = np.array([ox + d * math.cos(a), oy + d * math.sin(a)])
                elif kind == "zero":
                    xt_i = base[i] + rng.normal(0.0, 1e-3, 2)
                    if not _exactly_on_reference(p0, xt_i):
                        continue
                    robot = p0 + xt_i
                    if zero_heading != "any":
                        phi = rng.uniform(-0.49 * np.pi, 0.49 * np.pi)
                        phi += np.pi if zero_heading == "backward" else 0.0
                else:
                    rho = (rng.uniform(0.05, 1.0) * g.eps if kind == "inside"
                           else rng.uniform(g.eps, rho_max))
                    a = rng.uniform(-np.pi, np.pi)
                    robot = p0 + xt_i - rho * np.array([math.cos(a), math.sin(a)])
                delta = p0 + xt_i - robot
                if np.any(delta != 0.0):
                    bearing = wrap(math.atan2(delta[1], delta[0]) - phi)
                    if abs(bearing) > np.pi - 1e-6:
                        continue
                d = np.linalg.norm(obstacles[:, :2] - robot, axis=1)
                if np.any(np.abs(d - obstacles[:, 2] - cfg.obstacle_activation) < 1e-6):
                    continue
                break
            pose[b, i] = (*robot, phi)
            xt[b, i] = xt_i
    controls = rng.uniform(-1.0, 1.0, (n, m, 2)) * limits
    return pose, xt, s0, controls


def package_controls(cfg, pose, xt, s0, controls):
    """``(controls, world ref velocity, world ref acceleration)`` from the package's expert."""
    sim = FormationSim(cfg, num_envs=pose.shape[0], seed=0)
    sim.set_state(pose, xt, s0, controls)
    feats = sim.layout.unpack(sim.observe())
    c, s = np.cos(sim.pose[..., 2]), np.sin(sim.pose[..., 2])

    def to_world(body):
        return np.stack([c * body[..., 0] - s * body[..., 1], s * body[..., 0] + c * body[..., 1]],
                        -1)

    return ExpertPolicy(sim).controls(sim.observe()), to_world(feats["ref_vel"]), to_world(feats["ref_acc"])


# ------------------------------------------------------------------------------------------
# Tolerances
# ------------------------------------------------------------------------------------------
# v = gamma rho cos(dphi) involves no finite difference: oracle and package differ only
# by rounding (world vs body frame), ~1e-15 m/s; 1e-9 m/s leaves room for nothing else.
V_TOL = 1e-9
# The reference velocity carries the gradient's rounding (~1e-14 relative, see GRAD_STEP).
VEL_TOL = 1e-9
# The acceleration: Richardson leaves O(h^3) with h <= 1e-3 of the time scale on which any
# rho_i changes (i.e. <= 1e-9 relative), plus rounding amplified by 1/h: ~1e-14 / h with
# h >= ~1e-7 s here, i.e. <= ~1e-7 relative. 1e-6 (relative to 1 + |a|) bounds both.
ACC_RTOL = 1e-6
# omega outside the eps ball: no acceleration enters, only the velocity's ~1e-14 (measured:
# <= 5e-14 relative to 1 + |omega|). Inside it the heading rate (u x a) / |u|^2 inherits the
# acceleration's error over |u| (|u| >= ~0.05 m/s in these states; measured <= 4e-8).
OMEGA_RTOL_OUTSIDE = 1e-10
OMEGA_RTOL = 1e-6

UNSATURATED = {"v_max": math.inf, "omega_max": math.inf}
F64 = {"precision": "float64", "observation": {"dtype": "float64"}}


def _compare(cfg, states, *, check_kinematics=True):
    mine, vel, acc = oracle_controls(cfg, *states)
    oc = cfg.observation  # the observation clips: a valid comparison stays inside the box
    assert np.linalg.norm(vel, axis=-1).max() < oc.velocity_clip
    assert np.linalg.norm(acc, axis=-1).max() < oc.acceleration_clip
    theirs, their_vel, their_acc = package_controls(cfg, *states)
    if check_kinematics:
        np.testing.assert_allclose(their_vel, vel, rtol=0, atol=VEL_TOL,
                                   err_msg="reference velocity")
        err = np.abs(their_acc - acc) / (1.0 + np.abs(acc))
        assert err.max() <= ACC_RTOL, f"reference acceleration: max rel. error {err.max():.2e}"
    dv = np.abs(theirs[..., 0] - mine[..., 0])
    dw = np.abs(theirs[..., 1] - mine[..., 1]) / (1.0 + np.abs(mine[..., 1]))
    outside = _rho(cfg, states) >= cfg.gains.eps
    assert dv.max() <= V_TOL, f"v: max error {dv.max():.2e} m/s"
    assert dw.max() <= OMEGA_RTOL, f"omega: max rel. error {dw.max():.2e}"
    assert dw[outside].max(initial=0.0) <= OMEGA_RTOL_OUTSIDE, (
        f"omega outside the eps ball: max rel. error {dw[outside].max():.2e}")
    return mine, theirs


def _rho(cfg, states):
    pose, xt, s0, _ = states
    p0 = cfg.path.evaluate(s0, order=0)[0]
    return np.linalg.norm(p0[:, None] + xt - pose[..., :2], axis=-1)


# ------------------------------------------------------------------------------------------
# Tests
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", scenarios.names())
def test_unsaturated_expert_matches_the_oracle(name):
    cfg = scenarios.get(name, **F64, **UNSATURATED)
    if cfg.procedural is not None:  # one drawn task: a fixed scenario with obstacles
        cfg = draw_task(cfg, np.random.default_rng(5))[0]
    states = random_states(cfg, 12, seed=sum(map(ord, name)))
    rho = _rho(cfg, states)
    assert (rho == 0).any() and ((rho > 0) & (rho < cfg.gains.eps)).any() and (rho > 0.3).any()
    _compare(cfg, states)


@pytest.mark.parametrize("name", ["triangle_obstacle", "column_obstacles", "wedge_waypoints"])
def test_obstacle_avoidance_matches_the_oracle(name):
    cfg = scenarios.get(name, **F64, **UNSATURATED)
    states = random_states(cfg, 16, seed=7 + len(name))
    pose = states[0]
    obs = np.asarray(cfg.obstacles)
    d = np.linalg.norm(pose[:, :, None, :2] - obs[None, None, :, :2], axis=-1)
    active = d < obs[:, 2] + cfg.obstacle_activation
    assert active.sum() >= 10  # many robots feel an obstacle, some inside one
    assert (d < obs[:, 2]).any()
    mine, _ = _compare(cfg, states)
    # and the avoidance term is really there: without it the oracle would differ
    quiet = scenarios.with_overrides(cfg, obstacle_gain=0.0)
    without, _, _ = oracle_controls(quiet, *states)
    differs = np.abs(without[..., 1] - mine[..., 1]) > 1e-3
    assert np.array_equal(differs, active.any(axis=2))


def _on_obstacle_centre(heading: str):
    cfg = scenarios.get("triangle_obstacle", **F64, **UNSATURATED)
    states = random_states(cfg, 8, seed=3, at_end=False)
    pose = states[0]
    ox, oy, _ = cfg.obstacles[0]
    pose[:, 0, :2] = (ox, oy)  # robot 0 on the centre
    phi = np.linspace(-0.45, 0.45, 8) * np.pi
    pose[:, 0, 2] = phi if heading == "forward" else np.pi + phi
    return cfg, states


def test_robot_on_an_obstacle_centre_turns_by_minus_pi():
    """expert.py's documented convention at d = 0: weight kappa / d_min^2, angle -pi."""
    cfg, states = _on_obstacle_centre("forward")
    _compare(cfg, states, check_kinematics=False)


def test_robot_on_an_obstacle_centre_facing_back_turns_by_minus_pi():
    """The same facing back: the rotated zero vector is a signed zero (-0, +0), whose
    atan2 would be pi; the expert takes the bearing of the vector plus 0.0."""
    cfg, states = _on_obstacle_centre("backward")
    _compare(cfg, states, check_kinematics=False)


@pytest.mark.parametrize("name", ["triangle", "square_figure_eight"])
def test_robot_on_its_reference_facing_back_has_zero_bearing_error(name):
    cfg = scenarios.get(name, **F64, **UNSATURATED)
    states = random_states(cfg, 12, seed=2, zero_heading="backward")
    assert (_rho(cfg, states) == 0).sum() >= 5
    _compare(cfg, states)


@pytest.mark.parametrize("name", ["triangle", "square_figure_eight"])
def test_expert_with_control_limits_matches_where_speed_is_not_saturated(name):
    # finite limits as shipped (v_max 2 m/s, omega_max 4 rad/s): omega is often clipped,
    # v never (rho <= v_max / gamma), so the paper's and the package's bearing rates agree
    cfg = scenarios.get(name, **F64)
    states = random_states(cfg, 16, seed=11, rho_max=0.95 * cfg.v_max / cfg.gains.gamma)
    mine, _ = _compare(cfg, states)
    assert (np.abs(mine[..., 1]) == cfg.omega_max).sum() >= 5
    assert (np.abs(mine[..., 0]) < cfg.v_max).all()


def test_expert_with_saturated_speed_matches_the_paper():
    """The bearing rate's feed-forward uses the applied (saturated) speed, as the paper's
    phi_d under the robot's actual motion; docs/fidelity.md."""
    cfg = scenarios.get("triangle", **F64, omega_max=math.inf)
    states = random_states(cfg, 16, seed=5, rho_max=3.0)
    mine, theirs = oracle_controls(cfg, *states)[0], package_controls(cfg, *states)[0]
    assert (np.abs(mine[..., 0]) == cfg.v_max).sum() >= 10  # the case under test occurs
    np.testing.assert_array_equal(np.abs(theirs[..., 0] - mine[..., 0]) <= V_TOL, True)
    _compare(cfg, states)
