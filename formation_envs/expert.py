r"""Algorithm III.1 with reactive obstacle avoidance (paper, Sections III and IV.A).

Computed from what a robot observes (:mod:`formation_envs.observations`): its
reference's position :math:`r = (r_x, r_y)`, velocity :math:`u` and acceleration
:math:`a`, all in the robot's body frame, and its nearest obstacles. In the body
frame the bearing error is :math:`\Delta\varphi = \operatorname{atan2}(r_y, r_x)`
and :math:`\rho = \lVert r\rVert`, so

.. math::

    v &= \gamma\,\rho\cos\Delta\varphi = \gamma\,r_x \\
    \omega &= k\,\Delta\varphi + \dot\varphi_a
            + \sum_{\text{obstacles}} w_{oa}(d)\,\operatorname{wrap}(\varphi_{oa}-\varphi)

with the bearing rate (invariant under the rotation into the body frame)

.. math::

    \dot\varphi_d = \frac{r \times (u - (v, 0))}{\rho^2}, \qquad
    \dot\varphi_r = \frac{u \times a}{\lVert u\rVert^2}
    \quad(\text{heading rate of the reference's motion}),

where :math:`v` is the speed actually applied (after the control limits; the
paper's :math:`\dot\varphi_d` is the bearing rate under the applied motion),
blended inside the ball :math:`\rho \le \varepsilon` with the smoothstep
:math:`S(x) = 3x^2 - 2x^3`, :math:`x = \rho/\varepsilon` (docs/method.md §7.4):

.. math::

    \dot\varphi_a = S(x)\,\dot\varphi_d + (1 - S(x))\,\dot\varphi_r .

:math:`S(x)\dot\varphi_d = (3-2x)\,(r\times\dot r)/\varepsilon^2` is evaluated in
that cancelled form, so :math:`\dot\varphi_a` is continuous at
:math:`\rho=\varepsilon` and defined at :math:`\rho = 0`. The avoidance weight is
:math:`w_{oa}(d) = \kappa/d^2` for a centre distance :math:`d < R + d_{act}`
(radius :math:`R`, activation distance :math:`d_{act}`), 0 otherwise, and
:math:`\varphi_{oa}-\varphi = \pi + \operatorname{atan2}(o_y, o_x)` for the
obstacle centre :math:`o` in the body frame (pointing away from it). The result
is clipped to the control limits.

Singular points and what is done there:

* :math:`\rho = 0`: :math:`\Delta\varphi = 0`, :math:`\dot\varphi_a = \dot\varphi_r`.
* Reference at rest, :math:`\lVert u\rVert \to 0`: :math:`\dot\varphi_r` uses
  :math:`\max(\lVert u\rVert, u_\epsilon)^2` with :data:`REF_SPEED_EPS` in the
  denominator (bounded, 0 when the reference is still).
* Robot on an obstacle's centre: :math:`d` is floored at :data:`OBSTACLE_D_MIN`
  and the avoidance turns the robot by :math:`-\pi` (atan2(0, 0) = 0).
* Signed zeros: a zero vector rotated into the body frame can come out as
  ``(-0.0, +0.0)``, whose ``atan2`` is :math:`\pi`; both bearings are taken of the
  vector plus ``0.0`` (which turns ``-0.0`` into ``+0.0``), so the conventions above
  hold whatever the heading.

The computation is the compiled per-robot kernel :func:`expert_robot`;
:func:`expert_controls` applies it to any batch of observation features.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .config import ScenarioConfig
from .dynamics import clip, wheel_saturate, wrap
from .jit import kernel

#: Speed [m/s] below which the reference's heading rate is regularised.
REF_SPEED_EPS = 1e-3
#: Smallest obstacle-centre distance [m] used in the avoidance weight 1/d².
OBSTACLE_D_MIN = 1e-3


@dataclass(frozen=True)
class ExpertParams:
    """The constants Algorithm III.1 needs (taken from a :class:`ScenarioConfig`)."""

    gamma: float
    k: float
    eps: float
    obstacle_activation: float
    obstacle_gain: float
    v_max: float
    omega_max: float
    wheel_limit: float = math.inf
    half_base: float = 0.0

    @classmethod
    def from_config(cls, config: ScenarioConfig) -> ExpertParams:
        g = config.gains
        return cls(
            gamma=g.gamma,
            k=g.k,
            eps=g.eps,
            obstacle_activation=config.obstacle_activation,
            obstacle_gain=config.obstacle_gain,
            v_max=config.v_max,
            omega_max=config.omega_max,
            wheel_limit=config.wheel_limit,
            half_base=config.half_base,
        )

    @property
    def packed(self) -> np.ndarray:
        """The constants as the kernel's float64 array (field order)."""
        return np.array([self.gamma, self.k, self.eps, self.obstacle_activation,
                         self.obstacle_gain, self.v_max, self.omega_max, self.wheel_limit,
                         self.half_base])


@kernel
def smoothstep_at(x: float) -> float:
    """:math:`S(x) = 3x^2 - 2x^3` on [0, 1], 1 beyond."""
    x = min(x, 1.0)
    return x * x * (3.0 - 2.0 * x)


@kernel
def bearing_rate(rx: float, ry: float, dx: float, dy: float, ux: float, uy: float, ax: float,
                 ay: float, eps: float) -> float:
    r""":math:`\dot\varphi_a` of docs/method.md §7.4: reference at :math:`r`, moving at
    :math:`\dot r = d` relative to the robot and at :math:`u` (acceleration :math:`a`)
    over the ground; :math:`S(x)\dot\varphi_d = (3-2x)(r\times\dot r)/\varepsilon^2`
    inside the ball."""
    rho = math.sqrt(rx * rx + ry * ry)
    x = rho / eps
    coef = (3.0 - 2.0 * x) / eps**2 if x < 1.0 else 1.0 / max(rho, eps) ** 2
    bearing_part = (rx * dy - ry * dx) * coef  # = S(x) * phi_dot_d
    speed2 = max(ux * ux + uy * uy, REF_SPEED_EPS**2)
    phi_dot_r = (ux * ay - uy * ax) / speed2
    return bearing_part + (1.0 - smoothstep_at(x)) * phi_dot_r


@kernel
def expert_robot(q: np.ndarray, rx: float, ry: float, ux: float, uy: float, ax: float,
                 ay: float, centres: np.ndarray, radius: np.ndarray,
                 present: np.ndarray) -> tuple:
    r"""Algorithm III.1 with obstacle avoidance for one robot, in its body frame.

    Args:
        q: :attr:`ExpertParams.packed` (gamma, k, eps, activation, gain, v_max, omega_max,
            wheel_limit, half_base).
        rx, ry: Its reference relative to it [m].
        ux, uy, ax, ay: The reference's velocity [m/s] and acceleration [m/s²].
        centres: ``(n_ob, 2)`` obstacle centres relative to it [m].
        radius, present: ``(n_ob,)`` their radii [m], 1 for a real obstacle.

    Returns:
        ``(v [m/s], omega [rad/s])`` within the limits: the box, then the wheel-speed
        diamond (:func:`~formation_envs.dynamics.wheel_saturate`).
    """
    gamma, k, eps, activation, gain, v_max, omega_max = q[0], q[1], q[2], q[3], q[4], q[5], q[6]
    v = clip(gamma * rx, v_max)  # v = gamma rho cos(dphi), the speed applied
    dphi = math.atan2(ry + 0.0, rx + 0.0)
    omega = k * dphi + bearing_rate(rx, ry, ux - v, uy, ux, uy, ax, ay, eps)
    avoid = 0.0
    if gain != 0.0:
        for j in range(centres.shape[0]):
            ox, oy = centres[j, 0] + 0.0, centres[j, 1] + 0.0
            d = max(math.sqrt(ox * ox + oy * oy), OBSTACLE_D_MIN)
            if present[j] > 0.5 and d < radius[j] + activation:
                avoid += gain / (d * d) * wrap(math.pi + math.atan2(oy, ox))
    return wheel_saturate(v, clip(omega + avoid, omega_max), q[7], q[8])


@kernel
def _expert_all(q: np.ndarray, r: np.ndarray, u: np.ndarray, a: np.ndarray, centres: np.ndarray,
                radius: np.ndarray, present: np.ndarray, out: np.ndarray) -> None:
    for n in range(r.shape[0]):
        out[n, 0], out[n, 1] = expert_robot(q, r[n, 0], r[n, 1], u[n, 0], u[n, 1], a[n, 0],
                                            a[n, 1], centres[n], radius[n], present[n])


@kernel
def _bearing_rate_all(r: np.ndarray, d: np.ndarray, u: np.ndarray, a: np.ndarray, eps: float,
                      out: np.ndarray) -> None:
    for n in range(r.shape[0]):
        out[n] = bearing_rate(r[n, 0], r[n, 1], d[n, 0], d[n, 1], u[n, 0], u[n, 1], a[n, 0],
                              a[n, 1], eps)


def _rows(a: np.ndarray, n: int, tail: tuple[int, ...]) -> np.ndarray:
    """``a`` as a C-contiguous float64 array ``(n, *tail)``."""
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(n, *tail))


def smoothstep(x: np.ndarray) -> np.ndarray:
    """:math:`S(x) = 3x^2 - 2x^3` on [0, 1], 1 beyond (:func:`smoothstep_at`, elementwise)."""
    x = np.asarray(x, dtype=np.float64)
    flat = np.ascontiguousarray(x).reshape(-1)
    out = np.empty_like(flat)
    _smoothstep_all(flat, out)
    return out.reshape(x.shape)


@kernel
def _smoothstep_all(x: np.ndarray, out: np.ndarray) -> None:
    for n in range(x.shape[0]):
        out[n] = smoothstep_at(x[n])


def blended_bearing_rate(
    ref_pos: np.ndarray, rel_vel: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray, eps: float
) -> np.ndarray:
    r""":math:`\dot\varphi_a` of docs/method.md §7.4 (:func:`bearing_rate`), shape ``(...)``.

    Args:
        ref_pos: Reference relative to the robot ``(..., 2)`` [m].
        rel_vel: Its velocity relative to the robot, :math:`\dot r` ``(..., 2)`` [m/s].
        ref_vel: The reference's own velocity :math:`u` ``(..., 2)`` [m/s].
        ref_acc: The reference's acceleration :math:`a` ``(..., 2)`` [m/s²].
        eps: Blend radius :math:`\varepsilon` [m].
    """
    lead = np.shape(ref_pos)[:-1]
    n = int(np.prod(lead))
    out = np.empty(n)
    _bearing_rate_all(_rows(ref_pos, n, (2,)), _rows(rel_vel, n, (2,)), _rows(ref_vel, n, (2,)),
                      _rows(ref_acc, n, (2,)), float(eps), out)
    return out.reshape(lead)


def expert_controls(features: Mapping[str, np.ndarray], params: ExpertParams) -> np.ndarray:
    """Algorithm III.1 with obstacle avoidance, from observation features.

    Args:
        features: Named observation views (``ObservationLayout.unpack``) with at
            least ``ref_pos``, ``ref_vel``, ``ref_acc`` ``(..., 2)``, ``obstacles``
            ``(..., n_ob, 2)``, ``obstacle_radius`` and ``obstacle_present`` ``(..., n_ob)``.
        params: Expert constants.

    Returns:
        ``(..., 2)`` physical controls (v [m/s], omega [rad/s]) within the limits (float64).
    """
    r = np.asarray(features["ref_pos"])
    lead = r.shape[:-1]
    n_ob = np.shape(features["obstacle_radius"])[-1]
    n = int(np.prod(lead))
    out = np.empty((n, 2))
    _expert_all(params.packed, _rows(r, n, (2,)), _rows(features["ref_vel"], n, (2,)),
                _rows(features["ref_acc"], n, (2,)), _rows(features["obstacles"], n, (n_ob, 2)),
                _rows(features["obstacle_radius"], n, (n_ob,)),
                _rows(features["obstacle_present"], n, (n_ob,)), out)
    return out.reshape(*lead, 2)
