"""formation_envs.safety: the compiled barrier certificate against oracles it did not produce.

* quadprog (Goldfarb-Idnani as the maintained library implements it) on the QP rebuilt in
  plain numpy from rps's formulas (tests/barrier_states.py), on 240 random states: the
  filtered single-integrator velocities u (m/s, the kernel's ``scratch[:2m]``) and the
  unicycle controls after mapping back (v [m/s], omega [rad/s]) agree to 1e-6 absolute;
  the KKT conditions hold for our u (feasible; d - u a non-negative combination of the
  active normals, found by NNLS);
* the generic solver ``qp_identity`` against quadprog on random dense QPs (where
  constraints get dropped from the active set);
* no active constraint: the (clamped) input comes back; a head-on pair: the approach slows
  to what the barrier allows, hdot >= -gamma h^3;
* bad inputs raise ValueError naming the argument; the failure statuses.

tests/robotarium/test_barrier_rps.py compares with rps itself.
"""

from __future__ import annotations

import math
import pathlib
import sys

import numpy as np
import pytest
import quadprog
from scipy.optimize import nnls

from formation_envs import safety
from formation_envs.jit import kernel

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from barrier_states import (
    BOX,
    ELL,
    GAIN,
    RADIUS,
    obstacle_rows,
    random_obstacle_state,
    random_states,
    rps_qp,
    si_to_uni,
)

PARAMS = safety.barrier_params()


NO_OBSTACLES = np.zeros((0, 3))


def run_kernel(pose: np.ndarray, controls: np.ndarray, params: np.ndarray = PARAMS,
               obstacles: np.ndarray = NO_OBSTACLES):
    """``(status, filtered controls, u)`` of one kernel call."""
    m = pose.shape[0]
    out = np.array(controls, dtype=np.float64)
    scratch = np.full(safety.barrier_scratch_size(m, obstacles.shape[0]), np.nan)
    status = safety.barrier_kernel(np.ascontiguousarray(pose, dtype=np.float64), out, params,
                                   np.ascontiguousarray(obstacles, dtype=np.float64), scratch)
    return status, out, scratch[:2 * m].copy()


def quadprog_u(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """quadprog: min 1/2 x'Gx - a'x s.t. C'x >= b, with G = I, a = d, C = -A', b = -b."""
    return quadprog.solve_qp(np.eye(d.size), d, -a.T, -b)[0]


def test_matches_quadprog_and_kkt():
    states = random_states(seed=20261221, count=240)
    active_counts = []
    worst_u = worst_controls = 0.0
    for pose, controls in states:
        status, out, u = run_kernel(pose, controls)
        assert status >= 0
        a, b, d = rps_qp(pose, controls)
        x = quadprog_u(a, b, d)
        worst_u = max(worst_u, np.abs(u - x).max())
        worst_controls = max(worst_controls, np.abs(out - si_to_uni(pose, x)).max())
        # KKT for our u: primal feasibility, stationarity with multipliers >= 0 on the
        # active set (complementarity by construction).
        scale = 1e-9 * (1.0 + np.abs(b))
        slack = b - a @ u
        assert np.all(slack >= -scale)
        active = slack <= scale
        active_counts.append(int(active.sum()))
        if active.any():
            lam, residual = nnls(a[active].T, d - u)
            assert residual <= 1e-9
            assert np.all(lam >= 0.0)
        else:
            np.testing.assert_array_equal(u, d)
    assert worst_u <= 1e-6, worst_u
    assert worst_controls <= 1e-6, worst_controls
    counts = np.bincount(active_counts)
    assert counts[0] < 0.4 * len(states)  # most states have active constraints
    assert counts[3:].sum() >= 20  # and many have several


CLEARANCE = 0.07  # a body radius of 0.05 m and a margin of 0.02 m


def test_obstacle_rows_match_quadprog_and_kkt():
    """With obstacles: the QP of rps's rows plus the obstacle rows written out from the
    docs (barrier_states.obstacle_rows), solved by quadprog, on 200 random states."""
    rng = np.random.default_rng(20261224)
    params = safety.barrier_params(obstacle_clearance=CLEARANCE)
    active_obstacle_rows = 0
    worst = 0.0
    for t in range(200):
        m, k = 2 + t % 5, 1 + t % 3
        pose, controls, discs = random_obstacle_state(rng, m, k, CLEARANCE)
        status, out, u = run_kernel(pose, controls, params, discs)
        assert status >= 0
        a0, b0, d = rps_qp(pose, controls)
        a1, b1 = obstacle_rows(pose, discs, CLEARANCE)
        a, b = np.vstack([a0, a1]), np.concatenate([b0, b1])
        x = quadprog_u(a, b, d)
        worst = max(worst, np.abs(u - x).max(), np.abs(out - si_to_uni(pose, x)).max())
        scale = 1e-9 * (1.0 + np.abs(b))
        slack = b - a @ u
        assert np.all(slack >= -scale)
        active = slack <= scale
        active_obstacle_rows += int(active[len(b0):].sum())
        if active.any():
            lam, residual = nnls(a[active].T, d - u)
            assert residual <= 1e-9
        np.testing.assert_array_equal(
            safety.unicycle_barrier(pose, controls, obstacles=discs, obstacle_clearance=CLEARANCE),
            out)
    assert worst <= 1e-6, worst
    assert active_obstacle_rows >= 60  # the obstacle rows do bind


def _drive(pose: np.ndarray, desired, discs: np.ndarray, seconds: float,
           dt: float = 1e-3, filtered: bool = True, drift=(0.0, 0.0),
           push: float = 0.0) -> tuple[float, np.ndarray]:
    """Integrate unicycles (exact arcs over ``dt`` [s]) under ``desired`` controls ((m, 2), or
    a function of the poses giving them), filtered by the certificate with ``discs`` (and
    ``disturbance_bound=push``) at every step, every robot also carried by ``drift``
    [m/s]: ``(the smallest gap between a body (radius 0.05 m) and an obstacle's edge over
    the run [m], the final poses)``."""
    pose = pose.copy()
    smallest = np.inf
    for _ in range(round(seconds / dt)):
        want = desired(pose) if callable(desired) else desired
        u = (safety.unicycle_barrier(pose, want, obstacles=discs, obstacle_clearance=CLEARANCE,
                                     boundary=(-5.0, 5.0, -5.0, 5.0), disturbance_bound=push)
             if filtered else want)
        v, w = u[:, 0], u[:, 1]
        th = pose[:, 2]
        turning = np.abs(w) > 1e-12
        ws = np.where(turning, w, 1.0)
        dx = np.where(turning, v / ws * (np.sin(th + w * dt) - np.sin(th)), v * np.cos(th) * dt)
        dy = np.where(turning, -v / ws * (np.cos(th + w * dt) - np.cos(th)), v * np.sin(th) * dt)
        pose[:, 0] += dx + drift[0] * dt
        pose[:, 1] += dy + drift[1] * dt
        pose[:, 2] += w * dt
        centres = np.linalg.norm(pose[:, None, :2] - discs[None, :, :2], axis=2)
        smallest = min(smallest, float((centres - discs[None, :, 2]).min() - 0.05))
    return smallest, pose


def test_a_robot_driven_at_an_obstacle_keeps_its_margin():
    """Forward invariance (the barrier's theorem, h >= 0 from a safe start) in a run: a robot
    steered at a goal straight behind a disc (slightly off its centre) keeps at least its
    margin (0.02 m) off the edge and gets round it, on towards the goal; without the filter
    it drives through."""
    disc = np.array([[0.0, 0.0, 0.2]])
    goal = np.array([0.8, 0.0])

    def to_goal(pose: np.ndarray) -> np.ndarray:  # v = 0.2 cos(dphi), omega = 2 dphi
        offset = goal - pose[:, :2]
        turn = np.angle(np.exp(1j * (np.arctan2(offset[:, 1], offset[:, 0]) - pose[:, 2])))
        speed = 0.2 * np.cos(turn) * np.minimum(1.0, np.linalg.norm(offset, axis=1) / 0.05)
        return np.column_stack([speed, 2.0 * turn])

    pose = np.array([[-0.8, 0.03, 0.0]])
    gap, _ = _drive(pose, to_goal, disc, 12.0, filtered=False)
    assert gap < -0.2
    gap, end = _drive(pose, to_goal, disc, 12.0)
    assert gap >= CLEARANCE - 0.05 - 1e-3
    assert end[0, 0] > 0.5 and abs(end[0, 1]) < 0.1  # round the disc, near the goal


def test_the_disturbance_bound_holds_the_margin_against_a_drift():
    """A robot pushing at a disc while a 0.1 m/s drift carries it towards the disc: the
    plain rows let the drift press it in (the barrier only pushes back once inside); with
    disturbance_bound = 0.11 m/s it keeps its margin."""
    disc = np.array([[0.0, 0.0, 0.2]])
    pose = np.array([[-0.6, 0.0, 0.0]])
    desired = np.array([[0.2, 0.0]])
    gap, _ = _drive(pose, desired, disc, 10.0, dt=2e-3, drift=(0.1, 0.0))
    assert gap < 0.0  # body inside the disc
    gap, _ = _drive(pose, desired, disc, 10.0, dt=2e-3, drift=(0.1, 0.0), push=0.11)
    assert gap >= CLEARANCE - 0.05 - 1e-3


def test_disturbance_rows_match_quadprog():
    """disturbance_bound > 0: every row tightened as barrier_states writes it out from the
    docs, solved by quadprog (or found infeasible by both) on 120 random states."""
    rng = np.random.default_rng(99)
    push = 0.01
    params = safety.barrier_params(obstacle_clearance=CLEARANCE, disturbance_bound=push)
    solved = infeasible = 0
    for t in range(120):
        pose, controls, discs = random_obstacle_state(rng, 2 + t % 4, 1 + t % 2, CLEARANCE)
        status, _, u = run_kernel(pose, controls, params, discs)
        a0, b0, d = rps_qp(pose, controls, push=push)
        a1, b1 = obstacle_rows(pose, discs, CLEARANCE, push=push)
        a, b = np.vstack([a0, a1]), np.concatenate([b0, b1])
        try:
            x = quadprog_u(a, b, d)
        except ValueError:  # quadprog: "constraints are inconsistent, no solution"
            assert status == safety.INFEASIBLE
            infeasible += 1
            continue
        assert status >= 0
        np.testing.assert_allclose(u, x, rtol=0, atol=1e-6)
        solved += 1
    assert solved >= 100


def test_random_runs_never_enter_the_obstacles():
    """The same on random states: robots, discs ahead of them, constant random controls
    (arcs), 2 s at 1 ms: no body comes closer than its margin (to 1 mm) to any edge."""
    rng = np.random.default_rng(5)
    for t in range(12):
        pose, controls, discs = random_obstacle_state(rng, 2 + t % 3, 2, CLEARANCE)
        gap, _ = _drive(pose, controls, discs, 2.0)
        assert gap >= CLEARANCE - 0.05 - 1e-3, (t, gap)


def test_generic_solver_matches_quadprog():
    rng = np.random.default_rng(7)
    dropped = 0
    for _ in range(200):
        n, p = int(rng.integers(2, 9)), int(rng.integers(1, 25))
        a = rng.normal(size=(p, n))
        b = a @ rng.normal(size=n) + rng.exponential(0.3, p)  # feasible
        d = 3.0 * rng.normal(size=n)
        u = np.empty(n)
        status = safety.qp_identity(a, b, d, u, np.empty(safety.qp_scratch_size(n, p)))
        x = quadprog_u(a, b, d)
        np.testing.assert_allclose(u, x, rtol=0, atol=1e-8)
        dropped += status > np.sum(a @ x - b > -1e-9)
    assert dropped >= 20  # the drop path is exercised


def test_no_active_constraint_returns_clamped_input():
    pose = np.array([[-1.0, 0.0, 0.3], [0.0, 0.5, -2.0], [1.0, -0.4, 2.5]])
    controls = np.array([[0.05, 0.2], [-0.03, -0.5], [0.02, 0.0]])
    status, out, _ = run_kernel(pose, controls)
    assert status == 0
    np.testing.assert_allclose(out, controls, rtol=0, atol=1e-15)
    # Too fast: the points' velocities are clamped to 0.2 m/s, then mapped back.
    fast = np.array([[0.5, 1.0], [0.1, 6.0], [-0.3, 0.0]])
    _, out, u = run_kernel(pose, fast)
    _, _, d = rps_qp(pose, fast)
    np.testing.assert_allclose(np.linalg.norm(u.reshape(-1, 2), axis=1), 0.2, rtol=1e-14)
    np.testing.assert_allclose(u, d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out, si_to_uni(pose, d), rtol=0, atol=1e-14)
    # A non-default magnitude_limit is applied (rps would ignore it).
    slow = safety.unicycle_barrier(pose, fast, magnitude_limit=0.1)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    speed = np.hypot(c * slow[:, 0] - ELL * s * slow[:, 1], s * slow[:, 0] + ELL * c * slow[:, 1])
    np.testing.assert_allclose(speed, 0.1, rtol=1e-12)


def test_head_on_pair_slows_as_the_barrier_requires():
    gap = 0.25  # between the projected points [m], outside r = 0.17
    pose = np.array([[-gap / 2 - ELL, 0.0, 0.0], [gap / 2 + ELL, 0.0, math.pi]])
    controls = np.array([[0.2, 0.0], [0.2, 0.0]])
    status, out, u = run_kernel(pose, controls)
    assert status == 1
    e = np.array([-gap, 0.0])  # p_0 - p_1
    h = e @ e - RADIUS**2
    hdot = 2 * e @ (u[0:2] - u[2:4])
    assert hdot == pytest.approx(-GAIN * h**3, rel=1e-12)  # the barrier holds, tight
    assert hdot > 2 * e @ np.array([0.4, 0.0])  # slower than the requested approach
    np.testing.assert_allclose(out[:, 0], 0.5 * GAIN * h**3 / (2 * gap), rtol=1e-12)
    np.testing.assert_allclose(out[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(safety.unicycle_barrier(pose, controls), out, rtol=0, atol=0)


def test_public_function_is_the_kernel_and_leaves_inputs():
    for pose, controls in random_states(seed=3, count=16):
        before = controls.copy()
        _, expected, _ = run_kernel(pose, controls)
        got = safety.unicycle_barrier(pose, controls)
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(controls, before)


@kernel
def _batch(pose, controls, params, obstacles, scratch, status):
    for k in range(pose.shape[0]):
        status[k] = safety.barrier_kernel(pose[k], controls[k], params, obstacles, scratch[k])


def test_callable_from_another_kernel():
    states = random_states(seed=11, count=8, m_range=(5, 5))
    pose = np.stack([p for p, _ in states])
    controls = np.stack([c for _, c in states])
    expected = np.stack([run_kernel(p, c)[1] for p, c in states])
    scratch = np.empty((len(states), safety.barrier_scratch_size(5)))
    status = np.empty(len(states), dtype=np.int64)
    _batch(pose, controls, PARAMS, NO_OBSTACLES, scratch, status)
    assert np.all(status >= 0)
    np.testing.assert_array_equal(controls, expected)


GOOD_POSE = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 1.0]])
GOOD_CONTROLS = np.zeros((2, 2))


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"poses": np.zeros((2, 2))}, "poses"),
    ({"poses": np.zeros((0, 3)), "controls": np.zeros((0, 2))}, "poses"),
    ({"poses": np.array([[0.0, 0.0, np.nan], [0.5, 0.5, 1.0]])}, "poses"),
    ({"controls": np.zeros((3, 2))}, "controls"),
    ({"controls": np.array([[np.inf, 0.0], [0.0, 0.0]])}, "controls"),
    ({"barrier_gain": 0.0}, "barrier_gain"),
    ({"barrier_gain": np.nan}, "barrier_gain"),
    ({"safety_radius": 0.1}, "safety_radius"),
    ({"projection_distance": 0.0}, "projection_distance"),
    ({"magnitude_limit": 0.0}, "magnitude_limit"),
    ({"magnitude_limit": 10.5}, "magnitude_limit"),
    ({"obstacles": np.zeros((1, 2))}, "obstacles"),
    ({"obstacles": np.array([[0.0, 0.0, -0.1]])}, "obstacles"),
    ({"obstacles": np.array([[0.0, np.nan, 0.1]])}, "obstacles"),
    ({"obstacle_clearance": -0.01}, "obstacle_clearance"),
    ({"disturbance_bound": 1.5}, "disturbance_bound"),
    ({"boundary": (1.0, -1.0, -1.0, 1.0)}, "boundary"),
    ({"boundary": (-1.0, 1.0, 1.0, 1.0)}, "boundary"),
    ({"boundary": (-1.0, 1.0, 1.0)}, "boundary"),
    ({"boundary": (-1.0, 1.0, -np.inf, 1.0)}, "boundary"),
])
def test_bad_input_names_the_argument(kwargs, name):
    args = {"poses": GOOD_POSE, "controls": GOOD_CONTROLS, **kwargs}
    with pytest.raises(ValueError, match=f"^{name}"):
        safety.unicycle_barrier(args.pop("poses"), args.pop("controls"), **args)


def test_infeasible_and_failure_statuses():
    # u <= -1 and -u <= -1 (u >= 1): no solution.
    a, b = np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0])
    u = np.empty(1)
    assert safety.qp_identity(a, b, np.zeros(1), u, np.empty(safety.qp_scratch_size(1, 2))) \
        == safety.INFEASIBLE
    # A zero row with b < 0: infeasible at once.
    assert safety.qp_identity(np.zeros((1, 2)), np.array([-1.0]), np.ones(2), np.empty(2),
                              np.empty(safety.qp_scratch_size(2, 1))) == safety.INFEASIBLE
    # Two robots whose points coincide: the pair row is zero and its bound negative.
    pose = np.array([[0.0, 0.0, 0.0], [2 * ELL, 0.0, math.pi]])
    status, out, _ = run_kernel(pose, np.full((2, 2), 0.1))
    assert status == safety.INFEASIBLE
    np.testing.assert_array_equal(out, 0.0)
    # A point beyond both opposite walls' margins: boxed in.
    narrow = safety.barrier_params(boundary=(BOX[0], BOX[1], -0.05, 0.05))
    status, out, _ = run_kernel(GOOD_POSE[:1], np.full((1, 2), 0.1), narrow)
    assert status == safety.INFEASIBLE
    np.testing.assert_array_equal(out, 0.0)
    status, out, _ = run_kernel(np.array([[0.0, 0.0, np.nan]]), np.full((1, 2), 0.1))
    assert status == safety.NOT_FINITE
    np.testing.assert_array_equal(out, 0.0)
    out = np.full((2, 2), 0.1)
    assert safety.barrier_kernel(GOOD_POSE, out, PARAMS, NO_OBSTACLES, np.empty(10)) \
        == safety.SCRATCH_TOO_SMALL
    np.testing.assert_array_equal(out, 0.0)
