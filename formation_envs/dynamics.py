r"""Batched unicycle kinematics with exact zero-order-hold integration.

Each robot is a unicycle

.. math::

    \dot x = v \cos\varphi, \qquad \dot y = v \sin\varphi, \qquad \dot\varphi = \omega

with the controls :math:`(v, \omega)` [m/s, rad/s] held constant over a step of
length :math:`\tau` [s]. The solution is the circular arc

.. math::

    x(\tau) &= x + v\tau\,\big(\cos\varphi\, S(\theta) - \sin\varphi\, C(\theta)\big) \\
    y(\tau) &= y + v\tau\,\big(\sin\varphi\, S(\theta) + \cos\varphi\, C(\theta)\big) \\
    \varphi(\tau) &= \varphi + \theta, \qquad \theta = \omega\tau

with :math:`S(\theta) = \sin\theta/\theta` and :math:`C(\theta) = (1-\cos\theta)/\theta`.
Both are evaluated through the half angle :math:`h = \theta/2`,
:math:`S = \operatorname{sinc}(h)\cos h`, :math:`C = \operatorname{sinc}(h)\sin h`,
which is exact to rounding for every :math:`\theta`, including the straight-line
limit :math:`\omega \to 0` (no cancellation in :math:`1 - \cos\theta`).

All functions take arrays with any leading batch shape ``(..., )`` and never loop
in Python.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to ``[-pi, pi)``."""
    return np.mod(np.asarray(angle) + np.pi, TWO_PI) - np.pi


def saturate(controls: np.ndarray, v_max: float, omega_max: float) -> np.ndarray:
    """Clip controls ``(..., 2)`` = (v [m/s], omega [rad/s]) to ``|v| <= v_max``, ``|omega| <= omega_max``.

    Infinite limits leave the corresponding control untouched (the paper's
    unsaturated law).
    """
    out = np.array(controls, dtype=np.float64, copy=True)
    if np.isfinite(v_max):
        np.clip(out[..., 0], -v_max, v_max, out=out[..., 0])
    if np.isfinite(omega_max):
        np.clip(out[..., 1], -omega_max, omega_max, out=out[..., 1])
    return out


def _sinc_half(h: np.ndarray) -> np.ndarray:
    """sin(h)/h with the removable singularity at 0 filled in (1)."""
    sh = np.sin(h)
    out = np.ones_like(h)
    np.divide(sh, h, out=out, where=h != 0.0)
    return out


class ArcCoefficients:
    """Trigonometric factors of one heading, reused for several arc times.

    Args:
        heading: Headings :math:`\\varphi` [rad], any shape.
    """

    __slots__ = ("cos", "sin")

    def __init__(self, heading: np.ndarray) -> None:
        self.cos = np.cos(heading)
        self.sin = np.sin(heading)


def arc_displacement(
    trig: ArcCoefficients, v: np.ndarray, omega: np.ndarray, tau: float
) -> tuple[np.ndarray, np.ndarray]:
    """Displacement ``(dx, dy)`` [m] after ``tau`` [s] of constant ``(v, omega)``.

    Args:
        trig: cos/sin of the initial heading (see :class:`ArcCoefficients`).
        v: Linear speed [m/s], same shape as the heading.
        omega: Angular speed [rad/s], same shape.
        tau: Elapsed time [s] (a Python float, >= 0).
    """
    h = 0.5 * tau * omega
    sinc = _sinc_half(h)
    vs = v * tau * sinc
    s_cos = vs * np.cos(h)  # v*tau*S(theta)
    s_sin = vs * np.sin(h)  # v*tau*C(theta)
    dx = trig.cos * s_cos - trig.sin * s_sin
    dy = trig.sin * s_cos + trig.cos * s_sin
    return dx, dy


def unicycle_step(pose: np.ndarray, controls: np.ndarray, dt: float) -> np.ndarray:
    """Exact pose after ``dt`` [s] of zero-order-hold controls.

    Args:
        pose: ``(..., 3)`` = (x [m], y [m], phi [rad]).
        controls: ``(..., 2)`` = (v [m/s], omega [rad/s]), held over the step.
        dt: Step length [s].

    Returns:
        ``(..., 3)`` new pose, heading wrapped to ``[-pi, pi)``.
    """
    pose = np.asarray(pose, dtype=np.float64)
    controls = np.asarray(controls, dtype=np.float64)
    trig = ArcCoefficients(pose[..., 2])
    dx, dy = arc_displacement(trig, controls[..., 0], controls[..., 1], dt)
    out = np.empty(np.broadcast_shapes(pose.shape, controls.shape[:-1] + (3,)))
    out[..., 0] = pose[..., 0] + dx
    out[..., 1] = pose[..., 1] + dy
    out[..., 2] = wrap_angle(pose[..., 2] + controls[..., 1] * dt)
    return out


def unicycle_rhs(pose: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Right-hand side of the unicycle ODE, ``(..., 3)`` [m/s, m/s, rad/s]."""
    pose = np.asarray(pose, dtype=np.float64)
    v, omega = controls[..., 0], controls[..., 1]
    return np.stack([v * np.cos(pose[..., 2]), v * np.sin(pose[..., 2]), omega], axis=-1)
