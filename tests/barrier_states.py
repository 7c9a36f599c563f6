"""Random states for the barrier-certificate tests (tests/test_safety.py and
tests/robotarium/test_barrier_rps.py), and the QP rebuilt in plain numpy from rps's formulas.

A state is ``m`` unicycles whose projected points lie in the certificate's safe set (every
pair farther apart than ``r = safety_radius + projection_distance``, every point inside the
boundary shrunk by ``r / 2``, so that ``u = 0`` is feasible), some of them packed close
together or against a wall so that constraints are active, with controls drawn within
``|v| <= 0.2`` m/s, ``|omega| <= 3.6`` rad/s.
"""

from __future__ import annotations

import numpy as np

GAIN, SAFETY, ELL, LIMIT = 100.0, 0.12, 0.05, 0.2
BOX = (-1.6, 1.6, -1.0, 1.0)
RADIUS = SAFETY + ELL


def random_state(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    """``(pose (m, 3), controls (m, 2))``; see the module docstring."""
    x_lo, x_hi = BOX[0] + RADIUS / 2, BOX[1] - RADIUS / 2
    y_lo, y_hi = BOX[2] + RADIUS / 2, BOX[3] - RADIUS / 2
    points: list[np.ndarray] = []
    while len(points) < m:
        kind = int(rng.integers(3)) if points else 2 * int(rng.integers(2))  # 0 anywhere, 1 near, 2 wall
        if kind == 1:  # near an earlier point, just outside the safe distance
            angle = rng.uniform(-np.pi, np.pi)
            gap = RADIUS + rng.uniform(1e-3, 0.12)
            p = points[rng.integers(len(points))] + gap * np.array([np.cos(angle), np.sin(angle)])
        elif kind == 2:  # against a wall
            p = rng.uniform([x_lo, y_lo], [x_hi, y_hi])
            axis, side = rng.integers(2), rng.integers(2)
            lo, hi = (x_lo, x_hi) if axis == 0 else (y_lo, y_hi)
            p[axis] = hi - rng.uniform(1e-3, 0.1) if side else lo + rng.uniform(1e-3, 0.1)
        else:  # anywhere
            p = rng.uniform([x_lo, y_lo], [x_hi, y_hi])
        inside = x_lo < p[0] < x_hi and y_lo < p[1] < y_hi
        if inside and all(np.linalg.norm(p - q) > RADIUS * (1 + 1e-6) for q in points):
            points.append(p)
    pts = np.array(points)
    theta = rng.uniform(-np.pi, np.pi, m)
    pose = np.column_stack([pts[:, 0] - ELL * np.cos(theta), pts[:, 1] - ELL * np.sin(theta), theta])
    controls = np.column_stack([rng.uniform(-0.2, 0.2, m), rng.uniform(-3.6, 3.6, m)])
    return pose, controls


def random_states(seed: int, count: int, m_range: tuple[int, int] = (2, 9)):
    """``count`` states with ``m`` cycling through ``m_range`` (inclusive)."""
    rng = np.random.default_rng(seed)
    ms = np.arange(m_range[0], m_range[1] + 1)
    return [random_state(rng, int(ms[k % len(ms)])) for k in range(count)]


def rps_qp(pose: np.ndarray, controls: np.ndarray, gain: float = GAIN, safety: float = SAFETY,
           ell: float = ELL, limit: float = LIMIT, box=BOX, push: float = 0.0):
    """``(A, b, d)`` of the QP ``min |u - d|^2, A u <= b``, written out from rps's
    ``create_unicycle_barrier_certificate_with_boundary`` (its rows, its order, its clamp);
    ``push`` > 0 (not in rps): each bound lowered by the most a disturbance of each point's
    velocity up to ``push`` [m/s] can add to its row's left side (``4 |e| push`` for a pair,
    ``push`` for a wall)."""
    m = pose.shape[0]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    pts = np.column_stack([pose[:, 0] + ell * c, pose[:, 1] + ell * s])
    d = np.column_stack([c * controls[:, 0] - ell * s * controls[:, 1],
                         s * controls[:, 0] + ell * c * controls[:, 1]])
    norms = np.linalg.norm(d, axis=1)
    big = norms > limit
    d[big] *= (limit / norms[big])[:, None]
    r = safety + ell
    rows, rhs = [], []
    for i in range(m - 1):
        for j in range(i + 1, m):
            e = pts[i] - pts[j]
            row = np.zeros(2 * m)
            row[2 * i:2 * i + 2] = -2 * e
            row[2 * j:2 * j + 2] = 2 * e
            rows.append(row)
            rhs.append(gain * (e @ e - r**2) ** 3 - 4 * np.linalg.norm(e) * push)
    for k in range(m):
        x, y = pts[k]
        for axis, sign, value in ((1, 1, box[3] - r / 2 - y), (1, -1, -box[2] - r / 2 + y),
                                  (0, 1, box[1] - r / 2 - x), (0, -1, -box[0] - r / 2 + x)):
            row = np.zeros(2 * m)
            row[2 * k + axis] = sign
            rows.append(row)
            rhs.append(0.4 * gain * value**3 - push)
    return np.array(rows), np.array(rhs), d.reshape(-1)


def si_to_uni(pose: np.ndarray, u: np.ndarray, ell: float = ELL,
              omega_limit: float = np.pi) -> np.ndarray:
    """rps's ``si_to_uni_dyn``: SI velocities ``u`` (2 m,) to unicycle controls ``(m, 2)``."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    ux, uy = u[0::2], u[1::2]
    return np.column_stack([c * ux + s * uy,
                            np.clip((-s * ux + c * uy) / ell, -omega_limit, omega_limit)])


def random_obstacle_state(rng: np.random.Generator, m: int, k: int, clearance: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(pose (m, 3), controls (m, 2), obstacles (k, 3))``: a :func:`random_state` and ``k``
    discs (x, y, radius), each placed just outside the reach ``radius + clearance + ELL`` of
    a robot's point, most of them ahead of it (so that their rows are active), none within
    any point's reach (``u = 0`` stays feasible)."""
    pose, controls = random_state(rng, m)
    pts = pose[:, :2] + ELL * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    discs: list[np.ndarray] = []
    while len(discs) < k:
        j = int(rng.integers(m))
        radius = rng.uniform(0.0, 0.3)
        angle = pose[j, 2] + rng.normal(0.0, 0.6)  # mostly ahead of robot j
        centre = pts[j] + (radius + clearance + ELL + rng.uniform(1e-3, 0.1)) * np.array(
            [np.cos(angle), np.sin(angle)])
        if np.all(np.linalg.norm(pts - centre, axis=1) > (radius + clearance + ELL) * (1 + 1e-6)):
            discs.append(np.array([centre[0], centre[1], radius]))
    return pose, controls, np.array(discs)


def obstacle_rows(pose: np.ndarray, obstacles: np.ndarray, clearance: float,
                  gain: float = GAIN, ell: float = ELL, push: float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` of the obstacle rows, written out from docs/method.md §17: for robot i (outer)
    and disc k (inner), ``-2 (p_i - c_k)' u_i <= gain h^3 - 2 |p_i - c_k| push`` with
    ``h = |p_i - c_k|^2 - (R_k + clearance + ell)^2``."""
    m = pose.shape[0]
    pts = pose[:, :2] + ell * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    rows, rhs = [], []
    for i in range(m):
        for cx, cy, radius in obstacles:
            e = pts[i] - np.array([cx, cy])
            row = np.zeros(2 * m)
            row[2 * i:2 * i + 2] = -2 * e
            rows.append(row)
            rhs.append(gain * (e @ e - (radius + clearance + ell) ** 2) ** 3
                       - 2 * np.linalg.norm(e) * push)
    return np.array(rows).reshape(-1, 2 * m), np.array(rhs)
