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
Equivalently the robot moves along the chord of length
:math:`v\tau\,\operatorname{sinc}(h)` in the mid-arc direction
:math:`\varphi + h`, :math:`h = \theta/2`. That form is exact to rounding for
every :math:`\theta`, including the straight-line limit :math:`\omega \to 0`
(no cancellation in :math:`1 - \cos\theta`; :math:`\operatorname{sinc}(0) = 1`).

All functions take arrays with any leading batch shape ``(..., )`` and never loop
in Python.
"""

from __future__ import annotations

import math

import numpy as np

from .validation import as_float

TWO_PI = 2.0 * np.pi


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to ``[-pi, pi)``."""
    angle = as_float(angle)
    return angle - TWO_PI * np.floor((angle + np.pi) * (1.0 / TWO_PI))


def saturate(controls: np.ndarray, v_max: float, omega_max: float) -> np.ndarray:
    """Clip controls ``(..., 2)`` = (v [m/s], omega [rad/s]) to ``|v| <= v_max``, ``|omega| <= omega_max``.

    Infinite limits leave the corresponding control untouched (the paper's
    unsaturated law). Always returns a new array.
    """
    out = np.array(as_float(controls), copy=True)
    for k, limit in ((0, v_max), (1, omega_max)):
        if math.isfinite(limit):  # np.minimum/maximum: np.clip's wrapper is slow on tiny arrays
            np.minimum(out[..., k], limit, out=out[..., k])
            np.maximum(out[..., k], -limit, out=out[..., k])
    return out


_COMPLEX = {np.dtype(np.float64): np.complex128, np.dtype(np.float32): np.complex64}


def as_complex(a: np.ndarray) -> np.ndarray:
    """View real 2-vectors ``(..., 2)`` as complex numbers ``x + i y`` of shape ``(...)``.

    No copy is made (the last axis must be contiguous). Internally the hot kernels
    treat planar vectors as complex numbers: a rotation, a norm or a scaling of
    both components is then one numpy call instead of three to six.
    """
    return a.view(_COMPLEX[a.dtype])[..., 0]


def as_real(z: np.ndarray) -> np.ndarray:
    """View complex numbers ``(...)`` as real 2-vectors ``(..., 2)`` (no copy)."""
    return z[..., None].view(z.real.dtype)


def unit(angle: np.ndarray) -> np.ndarray:
    """:math:`e^{i\theta}` of real angles (built from cos and sin: numpy's complex64 exp is
    not vectorised and is ~20x slower)."""
    angle = as_float(angle)
    out = np.empty(angle.shape, dtype=_COMPLEX[angle.dtype])
    out.real = np.cos(angle)
    out.imag = np.sin(angle)
    return out


class ZohArcs:
    r"""Exact unicycle positions at ``samples`` equally spaced times of one step.

    With positions and headings as complex numbers, the arc above is
    :math:`z(\tau) = z + v\tau\,\operatorname{sinc}(h)\,e^{i(\varphi + h)}`,
    :math:`h = \omega\tau/2`. The sample times ``j dt / K`` share one complex
    exponential :math:`e^{i h_1}` (powers by multiplication), so a step costs one
    ``sin``/``cos`` evaluation whatever ``K``.

    Args:
        xy: ``(..., 2)`` positions at the step's start [m].
        heading: ``(...)`` complex unit headings :math:`e^{i\varphi}` at the step's start.
        v, omega: ``(...)`` held controls [m/s], [rad/s].
        dt: Step length [s].
        samples: Number ``K`` of sample times ``j * dt / K``, ``j = 1..K``.

    Attributes:
        positions: ``K + 1`` arrays ``(..., 2)``; index ``j`` is time ``j * dt / K``.
        end_heading: ``(...)`` complex unit heading at the step's end.
    """

    def __init__(
        self,
        xy: np.ndarray,
        heading: np.ndarray,
        v: np.ndarray,
        omega: np.ndarray,
        dt: float,
        samples: int = 1,
    ) -> None:
        tau1 = dt / samples
        h1 = (0.5 * tau1) * omega
        step = unit(h1)  # e^{i h_1}
        nonzero = h1 != 0.0
        z0 = as_complex(xy)
        self.positions: list[np.ndarray] = [xy]
        rot, direction = step, heading * step
        for j in range(1, samples + 1):
            if j > 1:
                rot = rot * step
                direction = direction * step  # e^{i(phi + h_j)}, the mid-arc direction
            sinc = np.divide(rot.imag, j * h1, out=np.ones_like(h1), where=nonzero)
            sinc *= v * (j * tau1)  # chord length v tau sinc(h_j)
            self.positions.append(as_real(z0 + sinc * direction))
        self.end_heading = direction * rot  # e^{i(phi + 2 h_K)}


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
    phi, v, omega = pose[..., 2], controls[..., 0], controls[..., 1]
    arcs = ZohArcs(np.ascontiguousarray(pose[..., :2]), unit(phi), v, omega, dt)
    out = np.empty(pose.shape)
    out[..., :2] = arcs.positions[-1]
    out[..., 2] = wrap_angle(phi + omega * dt)
    return out


def unicycle_rhs(pose: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Right-hand side of the unicycle ODE, ``(..., 3)`` [m/s, m/s, rad/s]."""
    pose = np.asarray(pose, dtype=np.float64)
    v, omega = controls[..., 0], controls[..., 1]
    return np.stack([v * np.cos(pose[..., 2]), v * np.sin(pose[..., 2]), omega], axis=-1)
