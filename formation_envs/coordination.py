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
at every stage time. A *descent safeguard* keeps Theorem II.1 true under any
time step: where a step would increase :math:`F(\tilde x_d)` (beyond rounding,
:data:`DESCENT_RTOL`), that env's step is redone with twice as many substeps,
up to :data:`MAX_REFINEMENTS` times; if it still fails the leader and the
references are held for that step (counted as a rejection). With the shipped scenarios no step is
ever refined (a tested property), so the safeguard only guards odd user settings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Gains
from .dynamics import ZohArcs, as_complex, as_real
from .formations import Formation
from .paths import MIN_PATH_SPEED, Path

#: A step is accepted when ``F_new <= F_old + rtol * (1 + F_old)``, ``rtol`` by precision.
DESCENT_RTOL = 1e-12
DESCENT_RTOL_FLOAT32 = 1e-5
#: Maximum number of substep doublings of the descent safeguard.
MAX_REFINEMENTS = 6


class RobotMotion:
    r"""The robots' zero-order-hold motion over one step (shared by every RK4 stage).

    With a constant drift :math:`d` the robots move as
    :math:`\dot x_i = v_i(\cos\varphi_i, \sin\varphi_i) + d`, i.e. along their exact arcs
    shifted by :math:`d\,t`.

    Args:
        xy: ``(B, m, 2)`` positions at the step's start [m].
        heading: ``(B, m)`` complex unit headings at the step's start.
        controls: ``(B, m, 2)`` held controls (v [m/s], omega [rad/s]).
        dt: Step length [s].
        drift: ``(2,)`` constant world velocity added to every robot [m/s], or ``None``.
    """

    def __init__(self, xy: np.ndarray, heading: np.ndarray, controls: np.ndarray, dt: float,
                 drift: np.ndarray | None = None):
        self.xy, self.heading, self.controls, self.dt = xy, heading, controls, dt
        self.drift = drift

    def arcs(self, substeps: int, idx: np.ndarray | None = None) -> ZohArcs:
        """Positions at the ``2 * substeps`` half-substep times (of the envs ``idx``)."""
        xy, heading, u = self.xy, self.heading, self.controls
        if idx is not None:
            xy, heading, u = xy[idx], heading[idx], u[idx]
        arcs = ZohArcs(xy, heading, u[..., 0], u[..., 1], self.dt, samples=2 * substeps)
        if self.drift is not None:
            tau = self.dt / (2 * substeps)
            arcs.positions = [p + self.drift * (j * tau) if j else p
                              for j, p in enumerate(arcs.positions)]
        return arcs


@dataclass
class Rates:
    """The coordination variables and their time derivatives at one state (all batched).

    Attributes:
        s0_dot: ``(B,)`` :math:`\\dot s_0`.
        arc_dot: ``(B,)`` leader speed along the path [m/s].
        xt_dot: ``(B, m, 2)`` :math:`d\\tilde x_{id}/dt` [m/s].
        p0, dp0: ``(B, 2)`` leader position [m] and :math:`dp_0/ds`.
        ddp0: ``(B, 2)`` :math:`d^2p_0/ds^2` (only when evaluated with ``order=2``).
        delta: ``(B, m, 2)`` reference minus robot position [m].
        rho: ``(B, m)`` tracking errors :math:`\\rho_i` [m].
        wait: ``(B, m)`` :math:`c\\,e^{-\\alpha\\rho_i}`.
        F: ``(B,)`` :math:`F(\\tilde x_d)`.
        grad: ``(B, m, 2)`` :math:`\\nabla F(\\tilde x_d)`.
    """

    s0_dot: np.ndarray
    arc_dot: np.ndarray
    xt_dot: np.ndarray
    p0: np.ndarray
    dp0: np.ndarray
    ddp0: np.ndarray | None
    delta: np.ndarray
    rho: np.ndarray
    wait: np.ndarray
    F: np.ndarray
    grad: np.ndarray

    def take(self, idx: np.ndarray) -> Rates:
        """The rates of the envs ``idx`` only."""
        return Rates(**{k: (None if v is None else v[idx]) for k, v in vars(self).items()})

    def put(self, idx: np.ndarray, other: Rates) -> None:
        """Overwrite the envs ``idx`` with ``other`` (in place)."""
        for k, v in vars(self).items():
            if v is not None:
                v[idx] = getattr(other, k)


class Coordination:
    """The leader and reference dynamics of one scenario.

    Args:
        path: Leader path.
        formation: Formation function.
        gains: The paper's gains (uses ``c, alpha, c0, alpha0``).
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
        m, dt = formation.m, self.dtype
        self._ones = np.ones(m, dtype=dt)
        # constant 0/1 matrices acting on flattened (B, 2m) vectors of all robots
        self._tile = np.tile(np.eye(2), m).astype(dt)  # (2, 2m): one 2-vector to every robot
        self._sum = np.kron(np.eye(m), np.ones((2, 1))).astype(dt)  # (2m, m): x + y per robot
        self._rep = np.ascontiguousarray(self._sum.T)  # (m, 2m): a scalar to both components

    def rates(
        self, s0: np.ndarray, xt: np.ndarray, robot_xy: np.ndarray, order: int = 1,
        value: bool = True,
    ) -> Rates:
        """Evaluate the coordination right-hand side.

        Args:
            s0: ``(B,)`` leader path parameters.
            xt: ``(B, m, 2)`` references in the leader frame [m].
            robot_xy: ``(B, m, 2)`` robot positions [m].
            order: 2 also evaluates :math:`p_0''` (for accelerations).
            value: Also evaluate :math:`F` (not needed inside an RK4 step; ``F`` is
                then ``None``).
        """
        # Planar vectors are handled as complex numbers x + iy (views, no copies): one
        # numpy call per vector operation, which suits a single env and large batches.
        g = self.gains
        derivs = self.path.evaluate(s0, order=order)
        p0, dp0 = derivs[0], derivs[1]
        delta = as_complex(xt) - as_complex(robot_xy)
        delta += as_complex(p0)[:, None]
        rho = np.abs(delta)
        arc_dot = np.exp((-g.alpha0) * (rho @ self._ones))
        moving = s0 < self.length
        arc_dot *= g.c0 if moving.all() else g.c0 * moving
        speed = np.abs(as_complex(dp0))
        np.maximum(speed, MIN_PATH_SPEED, out=speed)
        if value:
            F, grad = self.formation.value_and_gradient(xt)
        else:
            F, grad = None, self.formation.gradient(xt)
        wait = np.exp((-g.alpha) * rho)
        wait *= g.c
        return Rates(
            s0_dot=arc_dot / speed,
            arc_dot=arc_dot,
            xt_dot=as_real(as_complex(grad) * -wait),
            p0=p0,
            dp0=dp0,
            ddp0=derivs[2] if order >= 2 else None,
            delta=as_real(delta),
            rho=rho,
            wait=wait,
            F=F,
            grad=grad,
        )

    def _rk4(
        self,
        s0: np.ndarray,
        arc: np.ndarray,
        xt: np.ndarray,
        k1: Rates,
        arcs: ZohArcs,
        dt: float,
        substeps: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = dt / substeps
        pos = arcs.positions  # index j: time j * h / 2
        for j in range(substeps):
            r1 = k1 if j == 0 else self.rates(s0, xt, pos[2 * j], value=False)
            mid = pos[2 * j + 1]
            r2 = self.rates(s0 + 0.5 * h * r1.s0_dot, xt + (0.5 * h) * r1.xt_dot, mid, value=False)
            r3 = self.rates(s0 + 0.5 * h * r2.s0_dot, xt + (0.5 * h) * r2.xt_dot, mid, value=False)
            r4 = self.rates(s0 + h * r3.s0_dot, xt + h * r3.xt_dot, pos[2 * j + 2], value=False)
            w = h / 6.0
            s0 = s0 + w * (r1.s0_dot + 2.0 * (r2.s0_dot + r3.s0_dot) + r4.s0_dot)
            arc = arc + w * (r1.arc_dot + 2.0 * (r2.arc_dot + r3.arc_dot) + r4.arc_dot)
            xt = xt + w * (r1.xt_dot + 2.0 * (r2.xt_dot + r3.xt_dot) + r4.xt_dot)
        return np.minimum(s0, self.length), arc, xt

    def integrate(
        self,
        s0: np.ndarray,
        arc: np.ndarray,
        xt: np.ndarray,
        k1: Rates,
        motion: RobotMotion,
        substeps: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Rates, ZohArcs, np.ndarray]:
        """Advance leader and references over one step with the descent safeguard.

        Args:
            s0, arc, xt: State at the step's start (``(B,)``, ``(B,)``, ``(B, m, 2)``).
            k1: :meth:`rates` at that state (reused as the first RK4 stage).
            motion: The robots' motion over the step.
            substeps: RK4 substeps.

        Returns:
            ``(s0, arc, xt, rates, arcs, refinements)``: the new state, the rates
            at it (``order=2``), the robots' arcs over the step, and per env the
            number of substep doublings used (``-1`` where the leader and the
            references had to be held).
        """
        dt = motion.dt
        arcs = motion.arcs(substeps)
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging trial is rejected below
            s0_new, arc_new, xt_new = self._rk4(s0, arc, xt, k1, arcs, dt, substeps)
            end = arcs.positions[-1]
            rates = self.rates(s0_new, xt_new, end, order=2)
        refinements = np.zeros(s0.shape[0], dtype=np.int64)
        tol = k1.F + self.descent_rtol * (1.0 + k1.F)
        bad = np.flatnonzero(~(tol >= rates.F))  # NaN counts as an increase
        if bad.size:
            self._refine(bad, s0, arc, xt, k1, motion, substeps, tol, end,
                         (s0_new, arc_new, xt_new), rates, refinements)
        return s0_new, arc_new, xt_new, rates, arcs, refinements

    def _refine(
        self,
        bad: np.ndarray,
        s0: np.ndarray,
        arc: np.ndarray,
        xt: np.ndarray,
        k1: Rates,
        motion: RobotMotion,
        substeps: int,
        tol: np.ndarray,
        end: np.ndarray,
        new: tuple[np.ndarray, np.ndarray, np.ndarray],
        rates: Rates,
        refinements: np.ndarray,
    ) -> None:
        """Redo the rejected envs ``bad`` with 2, 4, ... times the substeps (in place)."""
        s0_new, arc_new, xt_new = new
        dt = motion.dt
        level = 0
        while bad.size and level < MAX_REFINEMENTS:
            level += 1
            n = substeps << level
            with np.errstate(over="ignore", invalid="ignore"):
                s_b, a_b, x_b = self._rk4(
                    s0[bad], arc[bad], xt[bad], k1.take(bad), motion.arcs(n, bad), dt, n
                )
                r_b = self.rates(s_b, x_b, end[bad], order=2)
            ok = tol[bad] >= r_b.F
            if level == MAX_REFINEMENTS:  # give up: hold the leader and the references
                s_b = np.where(ok, s_b, s0[bad])
                a_b = np.where(ok, a_b, arc[bad])
                x_b = np.where(ok[:, None, None], x_b, xt[bad])
                r_b = self.rates(s_b, x_b, end[bad], order=2)
                refinements[bad[~ok]] = -1
                ok[:] = True
            good = bad[ok]
            s0_new[good], arc_new[good], xt_new[good] = s_b[ok], a_b[ok], x_b[ok]
            rates.put(good, r_b.take(np.flatnonzero(ok)))
            refinements[good] = np.maximum(refinements[good], level)
            bad = bad[~ok]

    def reference_kinematics(
        self, rates: Rates, xt: np.ndarray, robot_vel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""World-frame velocity and acceleration of every reference.

        .. math::

            \dot x_{id} &= p_0'\dot s_0 + \dot{\tilde x}_{id} \\
            \ddot x_{id} &= p_0''\dot s_0^2 + p_0'\ddot s_0 + \ddot{\tilde x}_{id},\quad
            \ddot s_0 &= \dot s_0\Big(-\alpha_0\dot\rho_0
                - \frac{p_0'\cdot p_0''}{\lVert p_0'\rVert^2}\dot s_0\Big),\\
            \ddot{\tilde x}_{id} &= c\,e^{-\alpha\rho_i}\big(\alpha\dot\rho_i\nabla_iF
                - (\nabla^2F\,\dot{\tilde x}_d)_i\big),
            \quad \dot\rho_i = \frac{\Delta_i\cdot(\dot x_{id}-\dot x_i)}{\rho_i}

        where the robots' velocities :math:`\dot x_i` are those of their last
        applied controls (``robot_vel``), and :math:`\dot\rho_i = 0` at :math:`\rho_i = 0`.

        Args:
            rates: :meth:`rates` evaluated with ``order=2``.
            xt: ``(B, m, 2)`` references in the leader frame.
            robot_vel: ``(B, m, 2)`` robot velocities [m/s].

        Returns:
            ``(velocity (B, m, 2) [m/s], acceleration (B, m, 2) [m/s²])``.
        """
        g = self.gains
        sd = rates.s0_dot
        dp0, ddp0 = as_complex(rates.dp0), as_complex(rates.ddp0)
        vel = as_complex(rates.xt_dot) + (dp0 * sd)[:, None]
        num = (np.conj(as_complex(rates.delta)) * (vel - as_complex(robot_vel))).real
        rho_dot = np.divide(num, rates.rho, out=np.zeros_like(num), where=rates.rho > 0)
        speed2 = np.maximum(np.abs(dp0) ** 2, MIN_PATH_SPEED**2)
        curv = (np.conj(dp0) * ddp0).real
        s0_ddot = sd * ((-g.alpha0) * (rho_dot @ self._ones) - curv * sd / speed2)
        lead_acc = ddp0 * (sd * sd) + dp0 * s0_ddot
        hv = as_complex(self.formation.hvp(xt, rates.xt_dot))
        f = rates.wait * rho_dot
        f *= g.alpha
        acc = as_complex(rates.grad) * f
        acc -= hv * rates.wait
        acc += lead_acc[:, None]
        return as_real(vel), as_real(acc)
