r"""Coordination (paper, Section II): the virtual leader and the virtual references.

The leader moves along its path :math:`p_0` and each robot's reference
descends the formation function in the (translating) leader frame:

.. math::

    \dot s_0 = \frac{c_0\,e^{-\alpha_0\rho_0}}{\lVert p_0'(s_0)\rVert},\qquad
    \frac{d\tilde x_{id}}{dt} = -c\,e^{-\alpha\rho_i}\,\nabla_i F(\tilde x_d),\qquad
    \rho_i = \lVert x_i - p_0(s_0) - \tilde x_{id}\rVert,\quad \rho_0=\sum_i\rho_i .

Along any trajectory :math:`dF/dt = -\sum_i c\,e^{-\alpha\rho_i}\lVert\nabla_iF\rVert^2 \le 0`
(Theorem II.1). The leader stops at the end of its path (:math:`\dot s_0 = 0`
for :math:`s_0 \ge L`). The distance it has travelled, :math:`\ell_0` with
:math:`\dot\ell_0 = c_0 e^{-\alpha_0\rho_0}`, is integrated alongside (for the
progress reward).

Over one environment step the robots follow exact arcs (zero-order-hold
controls, :mod:`formation_envs.dynamics`), so the robot positions inside the
step are known in closed form; the leader and references are integrated with
classical RK4 over ``substeps`` substeps, evaluating the robot positions exactly
at every stage time (:func:`rk4`). A *descent safeguard* keeps Theorem II.1 true
under any time step (:func:`advance`): where a step would increase
:math:`F(\tilde x_d)` (beyond rounding, :data:`DESCENT_RTOL`), that env's step is
redone with twice as many substeps, up to :data:`MAX_REFINEMENTS` times; if it
still fails, the references are held for that step while the leader moves on
(``F`` of the references does not depend on :math:`s_0`), counted as a rejection.
With the shipped scenarios no step is ever refined (a tested property), so the
safeguard only guards odd user settings.

Everything here is a compiled per-env kernel, and what it reads and writes has names:

* ``task`` (:data:`Task`): the env's task, its parameter record ``task.p``
  (:data:`formation_envs.sim.MODEL`: gains, ``dt``, limits, the path's and the formation's
  kinds) and the packed parameters of its path (``path_f``, ``path_i``), formation
  (``form_f``, ``form_i``; :attr:`~formation_envs.paths.Path.kernel_args`,
  :attr:`~formation_envs.formations.Formation.kernel_args`), obstacles and reward weights;
* :data:`Lead`: the leader's rates and path point at one state (:func:`rates`);
* :data:`StepStart`: the state a step starts from and its rates (:func:`rk4`,
  :func:`advance`);
* :data:`StepScratch`, :data:`KinematicsScratch`: the scratch arrays of the step and of
  :func:`reference_kinematics`, by name.

Planar arrays are ``(m, 2)`` float64. Scratch arrays are passed in (the kernels allocate
nothing, :mod:`formation_envs.jit`).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .config import Gains
from .dynamics import arc_position
from .formations import Formation, hvp, value_gradient
from .jit import kernel
from .paths import MIN_PATH_SPEED, Path, path_at

#: One env's task as the kernels read it: its parameter record (``MODEL``), the packed
#: parameters of its path and formation, its obstacles ``(K, 3)`` and reward weights.
Task = namedtuple("Task", ("p", "path_f", "path_i", "form_f", "form_i", "obstacles",
                           "weights"))
#: :func:`rates` at one state: :math:`\dot s_0`, :math:`\dot\ell_0` (the leader's speed
#: [m/s]), :math:`F(\tilde x_d)`, and :math:`p_0`, :math:`p_0'`, :math:`p_0''` at :math:`s_0`.
Lead = namedtuple("Lead", ("s0_dot", "arc_dot", "f_refs", "p0x", "p0y", "dp0x", "dp0y",
                           "ddp0x", "ddp0y"))
#: Where a step starts: leader parameter, distance travelled [m], references ``(m, 2)``
#: [m], and their rates there (:math:`\dot s_0`, :math:`\dot\ell_0`,
#: :math:`\dot{\tilde x}_d` ``(m, 2)``).
StepStart = namedtuple("StepStart", ("s0", "arc", "xt", "s0_dot", "arc_dot", "xt_dot"))
#: Scratch of :func:`rk4` / :func:`advance`: ``(m, 2)`` arrays ``xy`` (robot positions at a
#: stage; at the step's end on return), ``stage``, ``k``, ``acc1``, ``acc23`` (RK4 stages
#: and sums), ``grad`` (:math:`\nabla F`), ``turn1`` (one sample's half-turn), ``turn``
#: (the step's half-turns on return); ``(m,)`` ``rho``, ``wait``; ``(6,)`` ``buf``.
StepScratch = namedtuple("StepScratch", ("xy", "stage", "k", "acc1", "acc23", "grad", "turn1",
                                         "turn", "rho", "wait", "buf"))
#: Scratch of :func:`reference_kinematics`: ``(m, 2)`` ``xt_dot``, ``hv`` (the Hessian
#: times :math:`\dot{\tilde x}_d`), ``shifted``, ``g_plus`` (of the formation's HVP);
#: ``(m,)`` ``rho_dot``.
KinematicsScratch = namedtuple("KinematicsScratch", ("xt_dot", "hv", "shifted", "g_plus",
                                                     "rho_dot"))

#: A step is accepted when ``F_new <= F_old + rtol * (1 + F_old)``, ``rtol`` by precision.
DESCENT_RTOL = 1e-12
DESCENT_RTOL_FLOAT32 = 1e-5
#: Maximum number of substep doublings of the descent safeguard.
MAX_REFINEMENTS = 6


class Coordination:
    """The leader and reference dynamics of one scenario (what the kernels are given).

    Args:
        path: Leader path.
        formation: Formation function.
        gains: The paper's gains (uses ``c, alpha, c0, alpha0``).
        dtype: Precision of the simulation (selects :attr:`descent_rtol`).

    Attributes:
        length: The path's end ``L`` (the leader stops there).
        descent_rtol: Relative tolerance of the descent safeguard.
    """

    def __init__(
        self, path: Path, formation: Formation, gains: Gains, dtype: np.dtype | str = np.float64
    ) -> None:
        self.path = path
        self.formation = formation
        self.gains = gains
        self.length = float(path.length)
        self.dtype = np.dtype(dtype)
        self.descent_rtol = DESCENT_RTOL if self.dtype == np.float64 else DESCENT_RTOL_FLOAT32


@kernel(inline=True)
def robot_positions(pose: np.ndarray, u: np.ndarray, drift_x: float, drift_y: float, t: float,
                    half_turn: np.ndarray, xy: np.ndarray) -> None:
    """Robot positions ``xy (m, 2)`` at time ``t`` into the step: exact arcs of the applied
    controls ``u (m, 2)`` from ``pose (m, 4)`` (x, y, cos phi, sin phi at the step's start),
    shifted by the drift ``d t``; ``half_turn (m, 2)``: cos and sin of ``omega t / 2``."""
    for i in range(pose.shape[0]):
        x, y = arc_position(pose[i, 0], pose[i, 1], pose[i, 2], pose[i, 3], u[i, 0], u[i, 1], t,
                            half_turn[i, 0], half_turn[i, 1])
        xy[i, 0] = x + drift_x * t
        xy[i, 1] = y + drift_y * t


@kernel(inline=True)
def _turn(rot: np.ndarray, by: np.ndarray) -> None:
    """``rot[i] <- rot[i] * by[i]`` as unit complex numbers (angles add)."""
    for i in range(rot.shape[0]):
        c, s = rot[i, 0], rot[i, 1]
        rot[i, 0] = c * by[i, 0] - s * by[i, 1]
        rot[i, 1] = s * by[i, 0] + c * by[i, 1]


@kernel(inline=True)
def rates(task: Task, s0: float, xt: np.ndarray, xy: np.ndarray, rho: np.ndarray,
          wait: np.ndarray, grad: np.ndarray, xt_dot: np.ndarray, hold_refs: bool,
          buf: np.ndarray, known_f: float) -> Lead:
    r"""The right-hand side of Section II at one state.

    .. math::

        \rho_i = \lVert p_0(s_0) + \tilde x_{id} - x_i\rVert,\quad
        \dot s_0 = \frac{c_0 e^{-\alpha_0\sum_i\rho_i}}{\lVert p_0'\rVert}\ (0\text{ for } s_0\ge L),
        \quad \dot{\tilde x}_{id} = -c\,e^{-\alpha\rho_i}\,\nabla_i F(\tilde x_d)

    Args:
        task: The env's task (:data:`Task`; uses ``c, alpha, c0, alpha0, length``, the kinds).
        s0: Leader path parameter.
        xt: References in the leader frame ``(m, 2)`` [m].
        xy: Robot positions ``(m, 2)`` [m].
        rho, wait: Out ``(m,)``: :math:`\rho_i` [m] and :math:`c\,e^{-\alpha\rho_i}`.
        grad, xt_dot: Out ``(m, 2)``: :math:`\nabla F` and :math:`\dot{\tilde x}_{id}` [m/s].
        hold_refs: References held (:math:`\dot{\tilde x}_{id} = 0`, ``F`` not evaluated).
        buf: Scratch ``(6,)`` for :func:`~formation_envs.paths.path_at`.
        known_f: :math:`F(\tilde x_d)` when ``grad`` already holds :math:`\nabla F` at ``xt``
            (the descent safeguard has just evaluated both), else NaN (evaluate them).

    Returns:
        :data:`Lead`.
    """
    p = task.p
    px, py, dpx, dpy, ddpx, ddpy = path_at(p.path_kind, task.path_f, task.path_i, s0, buf)
    m = xt.shape[0]
    rho0 = 0.0
    for i in range(m):
        dx, dy = (xt[i, 0] - xy[i, 0]) + px, (xt[i, 1] - xy[i, 1]) + py
        rho[i] = math.sqrt(dx * dx + dy * dy)
        rho0 += rho[i]
    arc_dot = p.c0 * math.exp(-p.alpha0 * rho0) if s0 < p.length else 0.0
    s0_dot = arc_dot / max(math.sqrt(dpx * dpx + dpy * dpy), MIN_PATH_SPEED)
    if hold_refs:
        value = 0.0
    elif math.isnan(known_f):
        value = value_gradient(p.form_kind, task.form_f, task.form_i, xt, grad)
    else:
        value = known_f
    for i in range(m):
        wait[i] = p.c * math.exp(-p.alpha * rho[i])
        xt_dot[i, 0] = 0.0 if hold_refs else grad[i, 0] * -wait[i]
        xt_dot[i, 1] = 0.0 if hold_refs else grad[i, 1] * -wait[i]
    return Lead(s0_dot, arc_dot, value, px, py, dpx, dpy, ddpx, ddpy)


@kernel(inline=True)
def _axpy(out: np.ndarray, x: np.ndarray, a: float, y: np.ndarray) -> None:
    """``out = x + a y`` for ``(m, 2)`` arrays."""
    for i in range(x.shape[0]):
        out[i, 0] = x[i, 0] + a * y[i, 0]
        out[i, 1] = x[i, 1] + a * y[i, 1]


@kernel(inline=True)
def rk4(task: Task, pose: np.ndarray, u: np.ndarray, start: StepStart, substeps: int,
        hold_refs: bool, out_xt: np.ndarray, ws: StepScratch) -> tuple:
    r"""Classical RK4 of the leader and the references over one step of ``p.dt``.

    With :math:`h = dt/n`, per substep :math:`j` (robot positions exact at
    :math:`t_j`, :math:`t_j + h/2`, :math:`t_j + h`):

    .. math::

        k_1 = f(t_j, y),\; k_2 = f(t_j + \tfrac h2, y + \tfrac h2 k_1),\;
        k_3 = f(t_j + \tfrac h2, y + \tfrac h2 k_2),\; k_4 = f(t_j + h, y + h k_3),\quad
        y \leftarrow y + \tfrac h6 (k_1 + 2(k_2 + k_3) + k_4)

    for :math:`y = (s_0, \ell_0, \tilde x_d)`; :math:`s_0` is capped at :math:`L` after the step.
    The robots' half-turns :math:`e^{i\omega t/2}` at the sample times :math:`t = j\,dt/2n`
    are powers of the first one (one sine and cosine per robot and call).

    Args:
        task: The env's task (:data:`Task`).
        pose, u: Robot poses at the step's start ``(m, 4)`` (x, y, cos phi, sin phi), applied
            controls ``(m, 2)``.
        start: The state the step starts from and its rates (:data:`StepStart`).
        substeps: Number of substeps :math:`n`.
        hold_refs: Keep the references where they are (the leader still moves).
        out_xt: Out ``(m, 2)``: references after the step.
        ws: Scratch (:data:`StepScratch`); on return ``ws.turn`` holds cos and sin of each
            robot's half-turn over the step, :math:`\omega\,dt/2`, and ``ws.xy`` the
            positions at the step's end.

    Returns:
        ``(s0, arc)`` after the step.
    """
    p = task.p
    xy, stage, k, acc1, acc23, turn1, turn = (ws.xy, ws.stage, ws.k, ws.acc1, ws.acc23,
                                              ws.turn1, ws.turn)
    xt, k1_xt_dot = start.xt, start.xt_dot
    sd1, ad1 = start.s0_dot, start.arc_dot
    h = p.dt / substeps
    tau = p.dt / (2 * substeps)
    m = xt.shape[0]
    for i in range(m):
        for c in range(2):
            out_xt[i, c] = xt[i, c]
            acc1[i, c] = 0.0 if hold_refs else k1_xt_dot[i, c]
        h1 = 0.5 * u[i, 1] * tau
        turn1[i, 0], turn1[i, 1] = math.cos(h1), math.sin(h1)
        turn[i, 0], turn[i, 1] = 1.0, 0.0
    s, a = start.s0, start.arc
    sd2 = ad2 = sd3 = ad3 = sd4 = ad4 = 0.0
    unknown = math.nan  # F and ∇F at the stages: to be evaluated
    for j in range(substeps):
        for st in range(4):  # the four stages; one evaluation site of the right-hand side
            if st == 1 or st == 3:  # xy: the robots at (2 j + 1) tau, then (2 j + 2) tau
                _turn(turn, turn1)
                robot_positions(pose, u, p.drift_x, p.drift_y, (2 * j + (st + 1) // 2) * tau,
                                turn, xy)
            if st == 0:
                if j == 0:  # k1 of the first substep is given
                    continue
                s_in, y_in, k_out = s, out_xt, acc1  # xy: the previous substep's end
            elif st == 1:
                _axpy(stage, out_xt, 0.5 * h, acc1)
                s_in, y_in, k_out = s + 0.5 * h * sd1, stage, acc23
            elif st == 2:
                _axpy(stage, out_xt, 0.5 * h, acc23)
                s_in, y_in, k_out = s + 0.5 * h * sd2, stage, k
            else:
                _axpy(stage, out_xt, h, k)
                s_in, y_in, k_out = s + h * sd3, stage, k
            lead = rates(task, s_in, y_in, xy, ws.rho, ws.wait, ws.grad, k_out, hold_refs,
                         ws.buf, unknown)
            sd, ad = lead.s0_dot, lead.arc_dot
            if st == 0:
                sd1, ad1 = sd, ad
            elif st == 1:
                sd2, ad2 = sd, ad
            elif st == 2:
                sd3, ad3 = sd, ad
                _axpy(acc23, acc23, 1.0, k)  # k2 + k3
            else:
                sd4, ad4 = sd, ad
        w = h / 6.0
        s = s + w * (sd1 + 2.0 * (sd2 + sd3) + sd4)
        a = a + w * (ad1 + 2.0 * (ad2 + ad3) + ad4)
        for i in range(m):
            for c in range(2):
                out_xt[i, c] = out_xt[i, c] + w * (acc1[i, c] + 2.0 * acc23[i, c] + k[i, c])
    return min(s, p.length), a


@kernel(inline=True)
def advance(task: Task, pose: np.ndarray, u: np.ndarray, start: StepStart, f_old: float,
            out_xt: np.ndarray, ws: StepScratch) -> tuple:
    r"""One step of the leader and the references with the descent safeguard.

    The step is accepted when :math:`F(\tilde x_d^{new}) \le F_{old} + r(1 + F_{old})`
    (:math:`r` = ``p.rtol``; NaN is never accepted); otherwise it is redone with
    ``substeps * 2**level`` substeps, ``level = 1 ...`` :data:`MAX_REFINEMENTS`; if
    that still fails, the references are held (:math:`\tilde x_d^{new} = \tilde x_d`)
    and only the leader is integrated, with ``p.substeps`` substeps.

    Args:
        f_old: :math:`F` of the references at the step's start; see :func:`rk4` for the rest.

    Returns:
        ``(s0, arc, refinements, F_new)``: the leader after the step, the number of
        doublings used (``-1``: references held) and :math:`F(\tilde x_d^{new})` (NaN when
        held); ``ws.grad`` holds :math:`\nabla F(\tilde x_d^{new})` (unless held), ``ws.xy``
        the robots' positions at the step's end and ``ws.turn`` their half-turns (see
        :func:`rk4`).
    """
    p = task.p
    tol = f_old + p.rtol * (1.0 + f_old)
    for level in range(MAX_REFINEMENTS + 2):  # one call site of rk4 (it is inlined)
        hold = level > MAX_REFINEMENTS
        s, a = rk4(task, pose, u, start, p.substeps if hold else p.substeps << level, hold,
                   out_xt, ws)
        if hold:
            return s, a, -1, np.nan
        f_new = value_gradient(p.form_kind, task.form_f, task.form_i, out_xt, ws.grad)
        if tol >= f_new:
            return s, a, level, f_new
    return start.s0, start.arc, -1, np.nan  # not reached


@kernel(inline=True)
def reference_kinematics(task: Task, lead: Lead, xt: np.ndarray, xy: np.ndarray,
                         rho: np.ndarray, wait: np.ndarray, grad: np.ndarray,
                         robot_vel: np.ndarray, vel: np.ndarray, acc: np.ndarray,
                         ks: KinematicsScratch) -> None:
    r"""World-frame velocity and acceleration of every reference.

    .. math::

        \dot x_{id} &= p_0'\dot s_0 + \dot{\tilde x}_{id} \\
        \ddot x_{id} &= p_0''\dot s_0^2 + p_0'\ddot s_0 + \ddot{\tilde x}_{id},\quad
        \ddot s_0 = \dot s_0\Big(-\alpha_0\sum_i\dot\rho_i
            - \frac{p_0'\cdot p_0''}{\lVert p_0'\rVert^2}\dot s_0\Big),\\
        \ddot{\tilde x}_{id} &= c\,e^{-\alpha\rho_i}\big(\alpha\dot\rho_i\nabla_iF
            - (\nabla^2F\,\dot{\tilde x}_d)_i\big),
        \quad \dot\rho_i = \frac{\Delta_i\cdot(\dot x_{id}-\dot x_i)}{\rho_i}

    where :math:`\Delta_i = p_0 + \tilde x_{id} - x_i` and the robots' velocities
    :math:`\dot x_i` are those of their last applied controls (``robot_vel``);
    :math:`\dot\rho_i = 0` at :math:`\rho_i = 0`.

    Args:
        task: The env's task (:data:`Task`).
        lead: :func:`rates`' result at this state (:data:`Lead`).
        xt, xy: References (leader frame) and robot positions ``(m, 2)``.
        rho, wait, grad: :func:`rates`' outputs at this state.
        robot_vel: ``(m, 2)`` robot velocities [m/s].
        vel, acc: Out ``(m, 2)``: reference velocity [m/s] and acceleration [m/s²].
        ks: Scratch (:data:`KinematicsScratch`).
    """
    p = task.p
    xt_dot, hv, rho_dot = ks.xt_dot, ks.hv, ks.rho_dot
    sd = lead.s0_dot
    px, py, dpx, dpy, ddpx, ddpy = (lead.p0x, lead.p0y, lead.dp0x, lead.dp0y, lead.ddp0x,
                                    lead.ddp0y)
    rho_dot_sum = 0.0
    m = xt.shape[0]
    for i in range(m):
        xt_dot[i, 0] = grad[i, 0] * -wait[i]
        xt_dot[i, 1] = grad[i, 1] * -wait[i]
        vel[i, 0] = xt_dot[i, 0] + dpx * sd
        vel[i, 1] = xt_dot[i, 1] + dpy * sd
        dx, dy = (xt[i, 0] - xy[i, 0]) + px, (xt[i, 1] - xy[i, 1]) + py
        num = dx * (vel[i, 0] - robot_vel[i, 0]) + dy * (vel[i, 1] - robot_vel[i, 1])
        rho_dot[i] = num / rho[i] if rho[i] > 0.0 else 0.0
        rho_dot_sum += rho_dot[i]
    speed2 = max(dpx * dpx + dpy * dpy, MIN_PATH_SPEED**2)
    curv = dpx * ddpx + dpy * ddpy
    s0_ddot = sd * (-p.alpha0 * rho_dot_sum - curv * sd / speed2)
    lead_ax, lead_ay = ddpx * (sd * sd) + dpx * s0_ddot, ddpy * (sd * sd) + dpy * s0_ddot
    hvp(p.form_kind, task.form_f, task.form_i, xt, xt_dot, hv, ks.shifted, ks.g_plus)
    for i in range(m):
        f = wait[i] * rho_dot[i] * p.alpha
        acc[i, 0] = grad[i, 0] * f - hv[i, 0] * wait[i] + lead_ax
        acc[i, 1] = grad[i, 1] * f - hv[i, 1] * wait[i] + lead_ay
