r"""The Robotarium's unicycle barrier certificate with a rectangular boundary, compiled.

A safety filter for unicycle controls after Wang, Ames and Egerstedt (2017), "Safety
barrier certificates for collisions-free multirobot systems" (IEEE Transactions on
Robotics), as the Robotarium's simulator ``rps`` implements it in
``rps.utilities.barrier_certificates.create_unicycle_barrier_certificate_with_boundary``:
the same projection, constraints and clamps, solved exactly instead of by cvxopt.

**Projection.** Robot :math:`i` at pose :math:`(x_i, y_i, \theta_i)` [m, m, rad] with
controls :math:`(v_i, \omega_i)` [m/s, rad/s] is represented by the point
:math:`l` [m] ahead of it (``projection_distance``), a single integrator:

.. math::

    p_i = \begin{pmatrix} x_i + l\cos\theta_i \\ y_i + l\sin\theta_i \end{pmatrix}, \qquad
    d_i = \dot p_i = \begin{pmatrix} \cos\theta_i & -l\sin\theta_i \\
                                     \sin\theta_i & \phantom{-}l\cos\theta_i \end{pmatrix}
          \begin{pmatrix} v_i \\ \omega_i \end{pmatrix} \quad \text{[m/s]}.

Each :math:`d_i` is then clamped to :math:`\|d_i\| \le c` (``magnitude_limit`` [m/s]):
:math:`d_i \leftarrow d_i \, c / \|d_i\|` where :math:`\|d_i\| > c`.

**The QP.** With :math:`u = (u_1, \dots, u_m) \in \mathbb R^{2m}` the filtered velocities of
the points, :math:`\gamma` the ``barrier_gain`` [1/(m^4 s)] and
:math:`r = r_s + l` (``safety_radius`` + ``projection_distance``, [m]),

.. math::

    \min_u \tfrac12 \|u - d\|^2 \quad \text{s.t.} \quad A u \le b,

with one row per pair :math:`i < j` (:math:`e = p_i - p_j`, :math:`h = \|e\|^2 - r^2`,
the barrier :math:`\dot h \ge -\gamma h^3`):

.. math::

    -2 e^\top (u_i - u_j) \le \gamma\, h^3,

and four rows per robot for the boundary
:math:`[x_{\min}, x_{\max}] \times [y_{\min}, y_{\max}]` (``boundary``, [m]), in rps's order:

.. math::

    u_{i,y} &\le 0.4\gamma\,(y_{\max} - r/2 - p_{i,y})^3, &
    -u_{i,y} &\le 0.4\gamma\,(-y_{\min} - r/2 + p_{i,y})^3, \\
    u_{i,x} &\le 0.4\gamma\,(x_{\max} - r/2 - p_{i,x})^3, &
    -u_{i,x} &\le 0.4\gamma\,(-x_{\min} - r/2 + p_{i,x})^3.

(rps uses the one gain for both kinds of rows, so :math:`0.4\gamma` is read in
1/(m^2 s) there.)

Rows are ordered as rps builds them: the pairs :math:`(0,1), (0,2), \dots, (m-2, m-1)`, then
the four boundary rows of robot 0, of robot 1, ...

**Obstacles** (not in rps; none unless given). For each robot :math:`i` and each disc
obstacle :math:`k` with centre :math:`c_k` and radius :math:`R_k` [m], one more row after
the walls (robot 0's obstacles first), with :math:`e = p_i - c_k`,
:math:`\rho_k = R_k + \delta + l` (:math:`\delta` the ``obstacle_clearance``: the
robot's body radius plus a margin) and :math:`h = \|e\|^2 - \rho_k^2`:

.. math::

    -2 e^\top u_i \le \gamma\, h^3 .

The obstacle does not move, so this is the pair row with :math:`u_j = 0`: it keeps
:math:`\dot h \ge -\gamma h^3`, hence :math:`h \ge 0` along the continuous-time flow
from a safe start. The body's centre lies :math:`l` behind its point, so
:math:`\|p_i - c_k\| \ge \rho_k` keeps the centre at least :math:`R_k + \delta` from
the obstacle's centre: the body at least the margin off the obstacle's edge.

**Unmodelled motion** (not in rps; off unless given). Where each point may move up to
:math:`w` [m/s] (``disturbance_bound``) faster than its controls command, with any
direction (a drift, actuation noise), every row is tightened so that the barrier holds
whatever that motion is: a pair row's bound by :math:`4\|e\| w` (both points may move,
:math:`|2 e^\top (\delta_i - \delta_j)| \le 4 \|e\| w`), an obstacle row's by
:math:`2 \|e\| w`, a wall row's by :math:`w`.

With every :math:`h \ge 0`, every point inside the shrunk boundary and :math:`w = 0`,
:math:`u = 0` is feasible (with :math:`w > 0` a point on the barrier's edge must move away,
and points pinned between constraints can make the QP infeasible).

**Back to the unicycle.**
:math:`v_i = \cos\theta_i\, u_{i,x} + \sin\theta_i\, u_{i,y}`,
:math:`\omega_i = (-\sin\theta_i\, u_{i,x} + \cos\theta_i\, u_{i,y}) / l`, then
:math:`\omega_i` clipped to :math:`\pm\pi` rad/s (rps's default ``angular_velocity_limit``).

**The solver** (:func:`qp_identity`) is the dual active-set method of Goldfarb and Idnani
(1983) specialised to the identity Hessian: it starts at the unconstrained optimum
:math:`u = d`, adds the most violated constraint (violation measured as a distance,
:math:`(a_q^\top u - b_q)/\|a_q\|`), steps along the projection of its normal onto the null
space of the active normals while the active constraints stay tight and their multipliers
non-negative, and drops a constraint whose multiplier would turn negative. The active
normals' orthonormal basis is kept by Gram-Schmidt (twice, for orthogonality to rounding)
and recomputed from scratch after a drop. It stops at a point satisfying the KKT
conditions to rounding; a violated constraint whose normal lies in the span of the active
ones with no multiplier able to give way proves the problem infeasible.

**Differences from rps.**

* rps solves the QP with cvxopt's interior-point method at the loose settings it sets
  globally on import (``reltol = feastol = 1e-2``, ``maxiters = 50``), so its result is
  only near the optimum (measured on 120 random states: up to 7 % of the 0.2 m/s speed
  limit, 0.014 m/s in v and 0.24 rad/s in omega, see ``tests/robotarium/test_barrier_rps.py``);
  this module solves it exactly (to rounding). With cvxopt's tolerances tightened the two
  agree to about 1e-8 m/s in v and 4e-7 rad/s in omega.
* rps's ``create_unicycle_barrier_certificate_with_boundary`` accepts a
  ``magnitude_limit`` but does not pass it on: its single-integrator certificate clamps at
  its own default, 0.2 m/s, whatever the user asked for. Here ``magnitude_limit`` is
  applied; at the default (0.2) the two coincide.
* On an infeasible problem (points closer than the barrier allows, e.g. two robots'
  points on top of each other, or boxed in against a wall) rps returns whatever cvxopt
  stopped at; here every robot gets zero controls (it stops), and the kernel returns a
  negative status.

**Kernel contract** (:func:`barrier_kernel`, callable from other numba kernels):
``barrier_kernel(pose, controls, params, obstacles, scratch) -> int`` with ``pose``
``(m, 3)`` float64 (x, y, theta), ``controls`` ``(m, 2)`` float64 (v, omega), filtered in
place, ``params`` the packed float64 array of :func:`barrier_params`, ``obstacles``
``(K, 3)`` float64 (x, y, radius [m]; ``K = 0``: rps's certificate), and ``scratch`` a
contiguous float64 1-D array of at least :func:`barrier_scratch_size` ``(m, K)`` entries
(its first ``2 m`` hold the filtered single-integrator velocities ``u`` on return). The
status is the number of active-set steps (``>= 0``: solved) or one of :data:`INFEASIBLE`,
:data:`ITERATION_CAP`, :data:`NOT_FINITE`, :data:`SCRATCH_TOO_SMALL`; on any negative status
the controls are set to zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .jit import ensure_compiled, kernel
from .validation import array, positive, real

# Packed parameter layout (barrier_params).
P_GAIN = 0  #: barrier gain gamma
P_SAFETY_RADIUS = 1  #: safety radius r_s [m]
P_PROJECTION = 2  #: projection distance l [m]
P_MAGNITUDE = 3  #: clamp of the points' speed [m/s]
P_X_MIN, P_X_MAX, P_Y_MIN, P_Y_MAX = 4, 5, 6, 7  #: boundary [m]
P_OMEGA_LIMIT = 8  #: clamp of the returned angular velocity [rad/s]
P_OBSTACLE_CLEARANCE = 9  #: distance a robot's centre keeps off an obstacle's edge [m]
P_DISTURBANCE = 10  #: bound on each point's unmodelled speed [m/s] (rps: 0)
N_PARAMS = 11  #: length of the packed parameter array
#: Largest ``magnitude_limit`` accepted [m/s] (the Robotarium's is 0.2).
MAX_MAGNITUDE = 10.0
#: Largest ``disturbance_bound`` accepted [m/s].
MAX_DISTURBANCE = 1.0

# Status codes (negative: failure; the controls are then zero).
INFEASIBLE = -1  #: no velocity satisfies every constraint
ITERATION_CAP = -2  #: the active-set loop ran past its cap (not seen in practice)
NOT_FINITE = -3  #: a pose, a control or a parameter is NaN or infinite
SCRATCH_TOO_SMALL = -4  #: scratch shorter than barrier_scratch_size(m)

#: Relative tolerance on a constraint's residual below which it counts as satisfied.
FEASIBILITY_TOL = 1e-12
#: A new normal whose part outside the active normals' span is below this fraction of its
#: length counts as linearly dependent on them.
DEPENDENCE_TOL = 1e-10


def qp_scratch_size(n: int, p: int) -> int:
    """Scratch length of :func:`qp_identity` for ``n`` variables and ``p`` constraints."""
    return 2 * n * n + 5 * n + 2 * p


def barrier_constraints(m: int, k: int = 0) -> int:
    """Number of rows of the barrier QP for ``m`` robots and ``k`` obstacles:
    ``m (m-1) / 2`` pairs + ``4 m`` walls + ``m k`` obstacle rows."""
    return m * (m - 1) // 2 + 4 * m + m * k


def barrier_scratch_size(m: int, k: int = 0) -> int:
    """Scratch length of :func:`barrier_kernel` for ``m`` robots and ``k`` obstacles."""
    n, p = 2 * m, barrier_constraints(m, k)
    return 4 * n + p * n + p + qp_scratch_size(n, p)


@kernel
def _orthonormalise(a: np.ndarray, act: np.ndarray, k: int, q: np.ndarray, r: np.ndarray) -> None:
    """QR of the ``k`` active normals ``a[act[c]]`` by Gram-Schmidt, twice: ``q`` holds the
    orthonormal columns (column ``c`` at ``q[c, :]``), ``r`` the upper triangle (``r[i, c]``)."""
    n = a.shape[1]
    for c in range(k):
        row = int(act[c])
        for i in range(n):
            q[c, i] = a[row, i]
        for i in range(c):
            r[i, c] = 0.0
        for _ in range(2):
            for i in range(c):
                dot = 0.0
                for t in range(n):
                    dot += q[i, t] * q[c, t]
                r[i, c] += dot
                for t in range(n):
                    q[c, t] -= dot * q[i, t]
        norm = 0.0
        for t in range(n):
            norm += q[c, t] * q[c, t]
        norm = math.sqrt(norm)
        r[c, c] = norm
        for t in range(n):
            q[c, t] /= norm


@kernel
def qp_identity(a: np.ndarray, b: np.ndarray, d: np.ndarray, u: np.ndarray,
                work: np.ndarray) -> int:
    r"""Solve :math:`\min_u \frac12\|u - d\|^2` s.t. :math:`a u \le b` exactly (to rounding).

    Goldfarb-Idnani's dual active-set method with the identity Hessian (module docstring).

    Args:
        a: ``(p, n)`` constraint normals (rows may be zero).
        b: ``(p,)`` right-hand sides.
        d: ``(n,)`` the unconstrained optimum.
        u: ``(n,)`` output: the solution.
        work: float64 scratch of at least :func:`qp_scratch_size` ``(n, p)`` entries.

    Returns:
        The number of active-set steps (adds and drops; 0 when ``d`` is feasible), or
        :data:`INFEASIBLE` / :data:`ITERATION_CAP`, when ``u`` holds the last iterate
        (not a solution).
    """
    p, n = a.shape
    q = work[0:n * n].reshape((n, n))  # orthonormal basis of the active normals, by rows
    r = work[n * n:2 * n * n].reshape((n, n))  # their R factor (upper triangle)
    o = 2 * n * n
    lam = work[o:o + n]  # multipliers of the active constraints
    act = work[o + n:o + 2 * n]  # indices of the active constraints (as floats)
    w = work[o + 2 * n:o + 3 * n]  # q a_q
    z = work[o + 3 * n:o + 4 * n]  # a_q's part outside the active span (the primal step)
    rr = work[o + 4 * n:o + 5 * n]  # R^-1 w: the active multipliers' rate (the dual step)
    o += 5 * n
    flag = work[o:o + p]  # 1.0 when active
    anorm = work[o + p:o + 2 * p]
    scale = 1.0
    for i in range(n):
        u[i] = d[i]
        scale = max(scale, abs(d[i]))
    for j in range(p):
        flag[j] = 0.0
        s = 0.0
        for i in range(n):
            s += a[j, i] * a[j, i]
        anorm[j] = math.sqrt(s)
    k = 0
    steps = 0
    cap = 10 * (n + p) + 10
    while True:
        # The most violated constraint, by distance (a zero row with b < 0 wins outright).
        qc = -1
        worst = 0.0
        for j in range(p):
            if flag[j] != 0.0:
                continue
            s = -b[j]
            for i in range(n):
                s += a[j, i] * u[i]
            if s <= FEASIBILITY_TOL * (abs(b[j]) + anorm[j] * scale):
                continue
            score = s / anorm[j] if anorm[j] > 0.0 else math.inf
            if score > worst:
                worst = score
                qc = j
        if qc < 0:
            return steps
        lam_q = 0.0
        while True:
            steps += 1
            if steps > cap:
                return ITERATION_CAP
            # w = Q a_q, z = a_q - Q^T w (twice), rr = R^-1 w.
            for i in range(n):
                z[i] = a[qc, i]
            for c in range(k):
                w[c] = 0.0
            for _ in range(2):
                for c in range(k):
                    dot = 0.0
                    for t in range(n):
                        dot += q[c, t] * z[t]
                    w[c] += dot
                    for t in range(n):
                        z[t] -= dot * q[c, t]
            for c in range(k - 1, -1, -1):
                s = w[c]
                for t in range(c + 1, k):
                    s -= r[c, t] * rr[t]
                rr[c] = s / r[c, c]
            znorm2 = 0.0
            for t in range(n):
                znorm2 += z[t] * z[t]
            # The dual step that zeroes an active multiplier first.
            t1 = math.inf
            t2 = math.inf
            block = -1
            for c in range(k):
                if rr[c] > 0.0:
                    ratio = lam[c] / rr[c]
                    if ratio < t1:
                        t1 = ratio
                        block = c
            dependent = math.sqrt(znorm2) <= DEPENDENCE_TOL * anorm[qc] or anorm[qc] == 0.0
            if dependent:
                if block < 0:
                    return INFEASIBLE
                step = t1
            else:
                s = -b[qc]
                for i in range(n):
                    s += a[qc, i] * u[i]
                t2 = max(s, 0.0) / znorm2  # the full step: constraint qc tight
                step = min(t1, t2)
                for i in range(n):
                    u[i] -= step * z[i]
            for c in range(k):
                lam[c] -= step * rr[c]
            lam_q += step
            if not dependent and (block < 0 or t2 <= t1):
                # Add qc: its basis vector is z / |z|, R grows by the column (w, |z|).
                znorm = math.sqrt(znorm2)
                for c in range(k):
                    r[c, k] = w[c]
                r[k, k] = znorm
                for e in range(n):
                    q[k, e] = z[e] / znorm
                act[k] = qc
                lam[k] = lam_q
                flag[qc] = 1.0
                k += 1
                break
            # Drop the blocking constraint and try qc again with the smaller active set.
            flag[int(act[block])] = 0.0
            for c in range(block, k - 1):
                act[c] = act[c + 1]
                lam[c] = lam[c + 1]
            k -= 1
            _orthonormalise(a, act, k, q, r)


@kernel
def barrier_kernel(pose: np.ndarray, controls: np.ndarray, params: np.ndarray,
                   obstacles: np.ndarray, scratch: np.ndarray) -> int:
    """Filter ``controls`` ``(m, 2)`` (v [m/s], omega [rad/s]) in place through the barrier
    certificate at ``pose`` ``(m, 3)``, keeping off the ``obstacles`` ``(K, 3)`` (x, y,
    radius [m]); ``params`` from :func:`barrier_params`, ``scratch`` of at least
    :func:`barrier_scratch_size` ``(m, K)`` float64 entries. Returns the status (module
    docstring); on a negative status the controls are zero.
    """
    m = pose.shape[0]
    n_obstacles = obstacles.shape[0]
    n = 2 * m
    p = m * (m - 1) // 2 + 4 * m + m * n_obstacles
    if scratch.shape[0] < 4 * n + p * n + p + 2 * n * n + 5 * n + 2 * p:
        for i in range(m):
            controls[i, 0] = 0.0
            controls[i, 1] = 0.0
        return SCRATCH_TOO_SMALL
    gain = params[P_GAIN]
    ell = params[P_PROJECTION]
    limit = params[P_MAGNITUDE]
    x_min, x_max = params[P_X_MIN], params[P_X_MAX]
    y_min, y_max = params[P_Y_MIN], params[P_Y_MAX]
    omega_limit = params[P_OMEGA_LIMIT]
    obstacle_gap = params[P_OBSTACLE_CLEARANCE] + ell
    push = params[P_DISTURBANCE]
    radius = params[P_SAFETY_RADIUS] + ell
    u = scratch[0:n]
    d = scratch[n:2 * n]
    pt = scratch[2 * n:3 * n]
    cs = scratch[3 * n:4 * n]
    o = 4 * n
    a = scratch[o:o + p * n].reshape((p, n))
    b = scratch[o + p * n:o + p * n + p]
    work = scratch[o + p * n + p:]
    finite = True
    for j in range(N_PARAMS):
        finite = finite and math.isfinite(params[j])
    for k in range(n_obstacles):
        for c in range(3):
            finite = finite and math.isfinite(obstacles[k, c])
    # Projected points, their velocities, the clamp.
    for i in range(m):
        c, s = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        cs[2 * i], cs[2 * i + 1] = c, s
        pt[2 * i] = pose[i, 0] + ell * c
        pt[2 * i + 1] = pose[i, 1] + ell * s
        v, om = controls[i, 0], controls[i, 1]
        dx = c * v - ell * s * om
        dy = s * v + ell * c * om
        finite = finite and math.isfinite(pt[2 * i]) and math.isfinite(pt[2 * i + 1])
        finite = finite and math.isfinite(dx) and math.isfinite(dy)
        norm = math.sqrt(dx * dx + dy * dy)
        if norm > limit:
            dx *= limit / norm
            dy *= limit / norm
        d[2 * i], d[2 * i + 1] = dx, dy
    if not finite:
        for i in range(m):
            controls[i, 0] = 0.0
            controls[i, 1] = 0.0
        return NOT_FINITE
    # The rows, in rps's order.
    for j in range(p):
        for i in range(n):
            a[j, i] = 0.0
    row = 0
    for i in range(m - 1):
        for j in range(i + 1, m):
            ex = pt[2 * i] - pt[2 * j]
            ey = pt[2 * i + 1] - pt[2 * j + 1]
            h = ex * ex + ey * ey - radius * radius
            a[row, 2 * i] = -2.0 * ex
            a[row, 2 * i + 1] = -2.0 * ey
            a[row, 2 * j] = 2.0 * ex
            a[row, 2 * j + 1] = 2.0 * ey
            b[row] = gain * h * h * h - 4.0 * math.sqrt(ex * ex + ey * ey) * push
            row += 1
    wall = 0.4 * gain
    half = 0.5 * radius
    for i in range(m):
        x, y = pt[2 * i], pt[2 * i + 1]
        a[row, 2 * i + 1] = 1.0
        b[row] = wall * (y_max - half - y) ** 3 - push
        a[row + 1, 2 * i + 1] = -1.0
        b[row + 1] = wall * (-y_min - half + y) ** 3 - push
        a[row + 2, 2 * i] = 1.0
        b[row + 2] = wall * (x_max - half - x) ** 3 - push
        a[row + 3, 2 * i] = -1.0
        b[row + 3] = wall * (-x_min - half + x) ** 3 - push
        row += 4
    for i in range(m):  # the obstacles (none in rps): pair rows whose partner stands still
        for k in range(n_obstacles):
            ex = pt[2 * i] - obstacles[k, 0]
            ey = pt[2 * i + 1] - obstacles[k, 1]
            reach = obstacles[k, 2] + obstacle_gap
            h = ex * ex + ey * ey - reach * reach
            a[row, 2 * i] = -2.0 * ex
            a[row, 2 * i + 1] = -2.0 * ey
            b[row] = gain * h * h * h - 2.0 * math.sqrt(ex * ex + ey * ey) * push
            row += 1
    status = qp_identity(a, b, d, u, work)
    if status < 0:
        for i in range(m):
            controls[i, 0] = 0.0
            controls[i, 1] = 0.0
        return status
    for i in range(m):
        c, s = cs[2 * i], cs[2 * i + 1]
        ux, uy = u[2 * i], u[2 * i + 1]
        controls[i, 0] = c * ux + s * uy
        controls[i, 1] = max(min((-s * ux + c * uy) / ell, omega_limit), -omega_limit)
    return status


def barrier_params(*, barrier_gain: float = 100.0, safety_radius: float = 0.12,
                   projection_distance: float = 0.05, magnitude_limit: float = 0.2,
                   boundary: Sequence[float] = (-1.6, 1.6, -1.0, 1.0),
                   angular_velocity_limit: float = math.pi,
                   obstacle_clearance: float = 0.0,
                   disturbance_bound: float = 0.0) -> np.ndarray:
    """The validated, packed float64 parameters of :func:`barrier_kernel` (length
    :data:`N_PARAMS`; layout ``P_*``). Arguments as :func:`unicycle_barrier`;
    ``angular_velocity_limit`` [rad/s] clips the returned omega (rps's default, pi).

    Raises:
        ValueError: naming the argument and its allowed range.
    """
    gain = positive("barrier_gain", barrier_gain)
    radius = real("safety_radius", safety_radius, low=0.12)
    ell = positive("projection_distance", projection_distance)
    limit = real("magnitude_limit", magnitude_limit, low=0.0, low_inclusive=False,
                 high=MAX_MAGNITUDE)
    omega_limit = positive("angular_velocity_limit", angular_velocity_limit, allow_inf=True)
    clearance = real("obstacle_clearance", obstacle_clearance, low=0.0, high=10.0)
    push = real("disturbance_bound", disturbance_bound, low=0.0, high=MAX_DISTURBANCE)
    box = array("boundary", boundary, (4,))
    if not box[0] < box[1]:
        raise ValueError(f"boundary: expected x_min < x_max, got x_min={box[0]:g}, x_max={box[1]:g}")
    if not box[2] < box[3]:
        raise ValueError(f"boundary: expected y_min < y_max, got y_min={box[2]:g}, y_max={box[3]:g}")
    out = np.empty(N_PARAMS)
    out[P_GAIN], out[P_SAFETY_RADIUS], out[P_PROJECTION], out[P_MAGNITUDE] = gain, radius, ell, limit
    out[P_X_MIN:P_Y_MAX + 1] = box
    out[P_OMEGA_LIMIT] = omega_limit
    out[P_OBSTACLE_CLEARANCE] = clearance
    out[P_DISTURBANCE] = push
    return out


def unicycle_barrier(poses: np.ndarray, controls: np.ndarray, *, barrier_gain: float = 100.0,
                     safety_radius: float = 0.12, projection_distance: float = 0.05,
                     magnitude_limit: float = 0.2,
                     boundary: Sequence[float] = (-1.6, 1.6, -1.0, 1.0),
                     obstacles: np.ndarray | None = None,
                     obstacle_clearance: float = 0.0,
                     disturbance_bound: float = 0.0) -> np.ndarray:
    """The controls closest to ``controls`` that the barrier certificate allows.

    Args:
        poses: ``(m, 3)`` = (x [m], y [m], theta [rad]), finite.
        controls: ``(m, 2)`` = (v [m/s], omega [rad/s]), finite.
        barrier_gain: gamma > 0 (how fast robots may approach each other and the walls).
        safety_radius: r_s >= 0.12 m (rps's bound, the robot's diameter); the points keep
            ``safety_radius + projection_distance`` apart.
        projection_distance: l > 0 m, how far ahead of each robot its point lies.
        magnitude_limit: clamp of each point's speed, in (0, 10] m/s (the Robotarium's
            0.2 by default). rps's ``create_unicycle_barrier_certificate_with_boundary``
            ignores its own argument and always clamps at 0.2 m/s; this function applies
            the value given (same result at the default).
        boundary: ``(x_min, x_max, y_min, y_max)`` [m] with ``x_min < x_max``, ``y_min < y_max``.
        obstacles: ``(K, 3)`` discs (x [m], y [m], radius [m] >= 0) to keep off (not in rps);
            ``None``: none, rps's certificate.
        obstacle_clearance: How far each robot's centre keeps off every obstacle's edge
            [m], in [0, 10]: its body radius plus a margin.
        disturbance_bound: ``w`` [m/s] in [0, 1], a bound on how fast each point moves
            beyond what its controls command (drift, actuation noise); every row is
            tightened so that the barrier holds under any such motion (module docstring).
            0: rps's rows.

    Returns:
        New ``(m, 2)`` float64 controls (v, omega), omega clipped to ``[-pi, pi]``. Where the
        QP is infeasible (module docstring) every robot gets zero controls.

    Raises:
        ValueError: naming the argument and its allowed range.
    """
    params = barrier_params(barrier_gain=barrier_gain, safety_radius=safety_radius,
                            projection_distance=projection_distance,
                            magnitude_limit=magnitude_limit, boundary=boundary,
                            obstacle_clearance=obstacle_clearance,
                            disturbance_bound=disturbance_bound)
    pose = np.ascontiguousarray(array("poses", poses, (None, 3)))
    m = pose.shape[0]
    if m < 1:
        raise ValueError("poses: expected at least one robot, got shape (0, 3)")
    out = np.ascontiguousarray(array("controls", controls, (m, 2)))
    discs = np.zeros((0, 3)) if obstacles is None else np.ascontiguousarray(
        array("obstacles", obstacles, (None, 3)))
    if np.any(discs[:, 2] < 0.0):
        raise ValueError("obstacles: expected radii >= 0 in column 2, got "
                         f"{discs[:, 2].min():g}")
    scratch = np.empty(barrier_scratch_size(m, discs.shape[0]))
    args = (pose, out, params, discs, scratch)
    ensure_compiled(barrier_kernel, args)
    barrier_kernel(*args)
    return out
