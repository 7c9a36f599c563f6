r"""Unicycle kinematics with exact zero-order-hold integration (compiled kernels).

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
Equivalently the robot moves along the chord of length
:math:`v\tau\,\operatorname{sinc}(h)` in the mid-arc direction
:math:`\varphi + h`, :math:`h = \theta/2` (:func:`arc_position`). That form is
exact to rounding for every :math:`\theta`, including the straight-line limit
:math:`\omega \to 0` (no cancellation in :math:`1 - \cos\theta`;
:math:`\operatorname{sinc}(0) = 1`).

The scalar kernels (:func:`arc_position`, :func:`wrap`, :func:`clip`) are what the
simulator's step kernel calls per robot; the array functions below apply them to
any batch shape.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel
from .validation import as_float

TWO_PI = 2.0 * math.pi


@kernel(inline=True)
def wrap(angle: float) -> float:
    """An angle [rad] wrapped to ``[-pi, pi)``."""
    return angle - TWO_PI * math.floor((angle + math.pi) * (1.0 / TWO_PI))


@kernel(inline=True)
def clip(u: float, limit: float) -> float:
    """``u`` clipped to ``[-limit, limit]`` (``limit = inf``: unchanged)."""
    return max(min(u, limit), -limit)


@kernel(inline=True)
def arc_position(x: float, y: float, cos_phi: float, sin_phi: float, v: float, omega: float,
                 t: float, cos_h: float, sin_h: float) -> tuple:
    r"""Position after ``t`` [s] of the controls ``(v, omega)`` held from the pose
    ``(x, y, phi)`` (given by :math:`\cos\varphi, \sin\varphi`): the chord
    :math:`v t\,\operatorname{sinc}(h)` along :math:`\varphi + h`, :math:`h = \omega t / 2`
    (its cosine and sine given: the integrator gets them by rotation, see
    :func:`~formation_envs.coordination.rk4`)."""
    h = 0.5 * omega * t
    chord = v * t * (1.0 if h == 0.0 else sin_h / h)  # v t sinc(h)
    return (x + chord * (cos_phi * cos_h - sin_phi * sin_h),  # cos(phi + h)
            y + chord * (sin_phi * cos_h + cos_phi * sin_h))  # sin(phi + h)


#: Relative margin by which :func:`wheel_saturate` stays inside the wheel-speed diamond, so
#: that rounding in a wheel-speed check (``rps`` recomputes the wheel speeds) never reads a
#: saturated control as above the limit.
DIAMOND_MARGIN = 1e-9


@kernel(inline=True)
def wheel_saturate(v: float, omega: float, wheel_limit: float, half_base: float) -> tuple:
    r"""``(v, omega)`` scaled into the differential drive's feasible set.

    A robot with wheel radius :math:`r`, axle length :math:`l` and wheel speeds
    :math:`|w_{l,r}| \le w_{max}` drives at :math:`v = r(w_r + w_l)/2`,
    :math:`\omega = r(w_r - w_l)/l`, so its feasible controls are the diamond

    .. math::

        |v| + \tfrac{l}{2}\,|\omega| \le r\,w_{max}

    (``wheel_limit`` :math:`= r w_{max}` [m/s], ``half_base`` :math:`= l/2` [m]). Outside
    it both controls are scaled by the same factor onto it (times
    :math:`1 -` :data:`DIAMOND_MARGIN`), which keeps the curvature :math:`\omega/v` of the
    commanded arc. ``wheel_limit = inf`` leaves them unchanged.
    """
    load = abs(v) + half_base * abs(omega)
    if load > wheel_limit:
        f = wheel_limit / load * (1.0 - DIAMOND_MARGIN)
        return v * f, omega * f
    return v, omega


@kernel(inline=True)
def saturate_controls(v: float, omega: float, v_max: float, omega_max: float,
                      wheel_limit: float, half_base: float) -> tuple:
    """``(v, omega)`` clipped to the box ``|v| <= v_max``, ``|omega| <= omega_max``, then
    scaled into the wheel-speed diamond (:func:`wheel_saturate`): the one saturation the
    simulator, :func:`saturate` and the barrier's output go through."""
    return wheel_saturate(clip(v, v_max), clip(omega, omega_max), wheel_limit, half_base)


@kernel
def _wrap_all(angle: np.ndarray, out: np.ndarray) -> None:
    for k in range(angle.shape[0]):
        out[k] = wrap(angle[k])


@kernel
def _saturate_all(u: np.ndarray, v_max: float, omega_max: float, wheel_limit: float,
                  half_base: float) -> None:
    for k in range(u.shape[0]):
        u[k, 0], u[k, 1] = saturate_controls(u[k, 0], u[k, 1], v_max, omega_max, wheel_limit,
                                             half_base)


@kernel
def _step_all(pose: np.ndarray, controls: np.ndarray, dt: float, out: np.ndarray) -> None:
    for k in range(pose.shape[0]):
        x, y, phi = pose[k, 0], pose[k, 1], pose[k, 2]
        v, omega = controls[k, 0], controls[k, 1]
        h = 0.5 * omega * dt
        out[k, 0], out[k, 1] = arc_position(x, y, math.cos(phi), math.sin(phi), v, omega, dt,
                                            math.cos(h), math.sin(h))
        out[k, 2] = wrap(phi + omega * dt)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to ``[-pi, pi)`` (:func:`wrap`; any shape, float dtype kept)."""
    angle = as_float(angle)
    flat = np.ascontiguousarray(angle, dtype=np.float64).reshape(-1)
    out = np.empty_like(flat)
    _wrap_all(flat, out)
    return out.reshape(angle.shape).astype(angle.dtype, copy=False)


def saturate(controls: np.ndarray, v_max: float, omega_max: float, wheel_limit: float = math.inf,
             half_base: float = 0.0) -> np.ndarray:
    """Clip controls ``(..., 2)`` = (v [m/s], omega [rad/s]) to ``|v| <= v_max``, ``|omega| <= omega_max``,
    then scale them into the wheel-speed diamond ``|v| + half_base |omega| <= wheel_limit``
    (:func:`wheel_saturate`; ``wheel_limit`` [m/s], ``half_base`` [m]).

    Infinite limits leave the corresponding control untouched (the paper's
    unsaturated law). Always returns a new array (float dtype kept).
    """
    controls = as_float(controls)
    out = np.array(controls, dtype=np.float64, order="C", copy=True)
    _saturate_all(out.reshape(-1, 2), float(v_max), float(omega_max), float(wheel_limit),
                  float(half_base))
    return out.astype(controls.dtype, copy=False)


def unicycle_step(pose: np.ndarray, controls: np.ndarray, dt: float) -> np.ndarray:
    """Exact pose after ``dt`` [s] of zero-order-hold controls.

    Args:
        pose: ``(..., 3)`` = (x [m], y [m], phi [rad]).
        controls: ``(..., 2)`` = (v [m/s], omega [rad/s]), held over the step.
        dt: Step length [s].

    Returns:
        ``(..., 3)`` new pose, heading wrapped to ``[-pi, pi)``.
    """
    pose, controls = np.broadcast_arrays(
        np.asarray(pose, dtype=np.float64)[..., :3],
        np.asarray(controls, dtype=np.float64)[..., [0, 1, 1]],
    )
    shape = pose.shape
    flat_pose = np.ascontiguousarray(pose).reshape(-1, 3)
    flat_u = np.ascontiguousarray(controls[..., :2]).reshape(-1, 2)
    out = np.empty_like(flat_pose)
    _step_all(flat_pose, flat_u, float(dt), out)
    return out.reshape(shape)


def unicycle_rhs(pose: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Right-hand side of the unicycle ODE, ``(..., 3)`` [m/s, m/s, rad/s] (for reference
    integrators in tests; the simulator integrates exactly)."""
    pose = np.asarray(pose, dtype=np.float64)
    v, omega = controls[..., 0], controls[..., 1]
    return np.stack([v * np.cos(pose[..., 2]), v * np.sin(pose[..., 2]), omega], axis=-1)
