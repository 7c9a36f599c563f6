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

blended inside the ball :math:`\rho \le \varepsilon` with the smoothstep
:math:`S(x) = 3x^2 - 2x^3`, :math:`x = \rho/\varepsilon` (METHOD.md §5):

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
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .config import ScenarioConfig
from .dynamics import wrap_angle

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
        )


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the planar cross product, ``(..., 2) x (..., 2) -> (...)``."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def smoothstep(x: np.ndarray) -> np.ndarray:
    """:math:`S(x) = 3x^2 - 2x^3` on [0, 1], 1 beyond."""
    x = np.minimum(x, 1.0)
    return x * x * (3.0 - 2.0 * x)


def blended_bearing_rate(
    ref_pos: np.ndarray, rel_vel: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray, eps: float
) -> np.ndarray:
    r""":math:`\dot\varphi_a` of METHOD.md §5 (see module docstring), shape ``(...)``.

    Args:
        ref_pos: Reference relative to the robot ``(..., 2)`` [m].
        rel_vel: Its velocity relative to the robot, :math:`\dot r` ``(..., 2)`` [m/s].
        ref_vel: The reference's own velocity :math:`u` ``(..., 2)`` [m/s].
        ref_acc: The reference's acceleration :math:`a` ``(..., 2)`` [m/s²].
        eps: Blend radius :math:`\varepsilon` [m].
    """
    rho = np.sqrt(ref_pos[..., 0] ** 2 + ref_pos[..., 1] ** 2)
    x = rho / eps
    inside = x < 1.0
    far = 1.0 / np.maximum(rho, eps) ** 2
    coef = np.where(inside, (3.0 - 2.0 * np.minimum(x, 1.0)) / eps**2, far)
    bearing_part = cross2(ref_pos, rel_vel) * coef  # = S(x) * phi_dot_d
    speed2 = np.maximum(ref_vel[..., 0] ** 2 + ref_vel[..., 1] ** 2, REF_SPEED_EPS**2)
    phi_dot_r = cross2(ref_vel, ref_acc) / speed2
    return bearing_part + (1.0 - smoothstep(x)) * phi_dot_r


def avoidance_turn_rate(
    centres: np.ndarray, radius: np.ndarray, present: np.ndarray, params: ExpertParams
) -> np.ndarray:
    r"""Summed avoidance term :math:`\sum w_{oa}(d)\,\operatorname{wrap}(\varphi_{oa}-\varphi)`.

    Args:
        centres: ``(..., n_ob, 2)`` obstacle centres in the body frame [m].
        radius: ``(..., n_ob)`` radii [m].
        present: ``(..., n_ob)`` 1 for real obstacles, 0 for empty slots.
        params: Expert constants.
    """
    if centres.shape[-2] == 0 or params.obstacle_gain == 0.0:
        return np.zeros(centres.shape[:-2])
    ox, oy = centres[..., 0], centres[..., 1]
    d = np.maximum(np.sqrt(ox * ox + oy * oy), OBSTACLE_D_MIN)
    active = (present > 0.5) & (d < radius + params.obstacle_activation)
    away = wrap_angle(np.pi + np.arctan2(oy, ox))
    weight = np.where(active, params.obstacle_gain / (d * d), 0.0)
    return np.sum(weight * away, axis=-1)


def expert_controls(features: Mapping[str, np.ndarray], params: ExpertParams) -> np.ndarray:
    """Algorithm III.1 with obstacle avoidance, from observation features.

    Args:
        features: Named observation views (``ObservationLayout.unpack``) with at
            least ``ref_pos``, ``ref_vel``, ``ref_acc`` ``(..., 2)``, ``obstacles``
            ``(..., n_ob, 2)``, ``obstacle_radius`` and ``obstacle_present`` ``(..., n_ob)``.
        params: Expert constants.

    Returns:
        ``(..., 2)`` physical controls (v [m/s], omega [rad/s]) within the limits.
    """
    r = np.asarray(features["ref_pos"], dtype=np.float64)
    u = np.asarray(features["ref_vel"], dtype=np.float64)
    a = np.asarray(features["ref_acc"], dtype=np.float64)
    v = params.gamma * r[..., 0]
    rel_vel = u.copy()
    rel_vel[..., 0] -= v
    dphi = np.arctan2(r[..., 1], r[..., 0])
    omega = (
        params.k * dphi
        + blended_bearing_rate(r, rel_vel, u, a, params.eps)
        + avoidance_turn_rate(
            np.asarray(features["obstacles"], dtype=np.float64),
            np.asarray(features["obstacle_radius"], dtype=np.float64),
            np.asarray(features["obstacle_present"], dtype=np.float64),
            params,
        )
    )
    out = np.stack([v, omega], axis=-1)
    if np.isfinite(params.v_max):
        np.clip(out[..., 0], -params.v_max, params.v_max, out=out[..., 0])
    if np.isfinite(params.omega_max):
        np.clip(out[..., 1], -params.omega_max, params.omega_max, out=out[..., 1])
    return out
