r"""Named per-robot reward terms: bounded, scale-free (weights and scales in
:class:`~formation_envs.config.RewardWeights`, whose docstring has the table).

Every term is a weight times a dimensionless value in :math:`[-1, 0]` (penalties) or
:math:`[0, 1]` (``progress``), so one robot's reward per step always lies in
``RewardWeights.bounds()``. Errors are mapped through the saturating
:func:`saturate`, :math:`x \mapsto x/(1+x)`, which is linear near 0 (precision at
the paper's scale still pays) and tends to 1 for large errors.

The terms of one robot are the compiled kernel :func:`robot_terms` (called by the
simulator's step kernel); :func:`reward_terms` applies it to batches.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .config import RewardWeights, ScenarioConfig
from .jit import kernel

#: Names of the reward terms, in the order they are reported.
REWARD_TERMS: tuple[str, ...] = (
    "tracking",
    "formation",
    "progress",
    "control",
    "smoothness",
    "obstacle_margin",
    "robot_margin",
    "obstacle_collision",
    "robot_collision",
    "intervention",
)

#: The terms' shape parameters (length scales [m], the far share) packed after the weights
#: (:func:`packed_weights`).
REWARD_SHAPE: tuple[str, ...] = ("tracking_scale", "safety_distance", "tracking_far_scale",
                                  "tracking_far_share")
#: Where each weight and scale sits in :func:`packed_weights`' array, by name: the kernels
#: read ``w[W.obstacle_margin]``, ``w[W.tracking_scale]``; one table for both sides.
W = namedtuple("RewardSlots", REWARD_TERMS + REWARD_SHAPE)(*range(len(REWARD_TERMS)
                                                                 + len(REWARD_SHAPE)))


def effort_scale(config: ScenarioConfig) -> np.ndarray:
    """``(2,)`` normalisation of the controls in the ``control`` / ``smoothness`` terms and
    the effort metric: ``(v_max, omega_max)``, with 1 in place of an unlimited control."""
    return np.array([x if math.isfinite(x) else 1.0 for x in (config.v_max, config.omega_max)])


def packed_weights(weights: RewardWeights) -> np.ndarray:
    """The kernel's ``(14,)`` array, laid out as :data:`W`: the weights in
    :data:`REWARD_TERMS` order, then the shape parameters :data:`REWARD_SHAPE`."""
    values = {**weights.weights, **{k: getattr(weights, k) for k in REWARD_SHAPE}}
    return np.array([values[name] for name in W._fields])


@kernel(inline=True)
def saturate(x: float) -> float:
    r""":math:`x/(1+x)` for :math:`x \ge 0`: 0 at 0, slope 1 there, below 1 everywhere."""
    return x / (1.0 + x)


#: :math:`1/(2\sqrt 2)`: the ``intervention`` term's value per unit of change of the
#: normalised controls; both reversed in full (a change of :math:`2\sqrt 2`) cost its weight.
INTERVENTION_UNIT = 1.0 / (2.0 * math.sqrt(2.0))


@kernel(inline=True)
def margin_violation(gap: float, safety_distance: float) -> float:
    r""":math:`\min(1, \max(0, 1 - g/d_s))`: 0 beyond the safety distance, 1 at contact."""
    return min(max(1.0 - gap * (1.0 / safety_distance), 0.0), 1.0)


@kernel(inline=True)
def robot_terms(w: np.ndarray, rho: float, formation_error: float, progress: float, u0: float,
                u1: float, prev0: float, prev1: float, obstacle_gap: float,
                robot_gap: float, intervention: float) -> tuple:
    r"""The ten terms of one robot, in :data:`REWARD_TERMS` order.

    Args:
        w: :func:`packed_weights`.
        rho: Its tracking error after the step [m].
        formation_error: :math:`e = \sqrt{F(x - x_0)/F_s}` after the step.
        progress: The leader's distance this step over ``c0 * dt``.
        u0, u1: Its commanded controls of this step over the limits.
        prev0, prev1: Those of the previous step (0 after a reset).
        obstacle_gap, robot_gap: Clearance to the nearest obstacle's surface (or the
            centre's distance to the nearest wall, if nearer) and gap to the nearest other
            robot's body [m] (``nan``: none; the terms are then 0). Bodies in contact
            (``robot_gap <= 0``, centres at most a diameter apart, as the Robotarium counts
            a collision) or a centre past a wall or inside an obstacle (``< 0``) collide.
        intervention: :math:`\lVert\hat u_{cmd} - \hat u\rVert`, how far the safety
            filter moved its normalised controls this step (0 without a filter).
    """
    a0, a1 = min(max(u0, -1.0), 1.0), min(max(u1, -1.0), 1.0)
    d0, d1 = a0 - min(max(prev0, -1.0), 1.0), a1 - min(max(prev1, -1.0), 1.0)
    effort = min(0.5 * (a0 * a0 + a1 * a1), 1.0)
    jerk = min((d0 * d0 + d1 * d1) * 0.125, 1.0)
    obstacle_margin = obstacle_collision = robot_margin = robot_collision = 0.0
    if not math.isnan(obstacle_gap):
        obstacle_margin = -w[W.obstacle_margin] * margin_violation(obstacle_gap,
                                                                   w[W.safety_distance])
        obstacle_collision = -w[W.obstacle_collision] if obstacle_gap < 0.0 else 0.0
    if not math.isnan(robot_gap):
        robot_margin = -w[W.robot_margin] * margin_violation(robot_gap, w[W.safety_distance])
        robot_collision = -w[W.robot_collision] if robot_gap <= 0.0 else 0.0  # as rps: <= 2r
    far = w[W.tracking_far_share]
    tracking = (1.0 - far) * saturate(rho * (1.0 / w[W.tracking_scale]))
    if far > 0.0:
        tracking += far * saturate(rho * (1.0 / w[W.tracking_far_scale]))
    return (-w[W.tracking] * tracking,
            -w[W.formation] * saturate(formation_error),
            w[W.progress] * min(max(progress, 0.0), 1.0),
            -w[W.control] * effort,
            -w[W.smoothness] * jerk,
            obstacle_margin, robot_margin, obstacle_collision, robot_collision,
            -w[W.intervention] * min(intervention * INTERVENTION_UNIT, 1.0))


@kernel
def _terms_all(w: np.ndarray, rho: np.ndarray, formation_error: np.ndarray,
               progress: np.ndarray, u: np.ndarray, prev: np.ndarray, obstacle_gap: np.ndarray,
               robot_gap: np.ndarray, intervention: np.ndarray, out: np.ndarray) -> None:
    for b in range(rho.shape[0]):
        for i in range(rho.shape[1]):
            terms = robot_terms(w, rho[b, i], formation_error[b], progress[b], u[b, i, 0],
                                u[b, i, 1], prev[b, i, 0], prev[b, i, 1], obstacle_gap[b, i],
                                robot_gap[b, i], intervention[b, i])
            for k in range(len(terms)):
                out[k, b, i] = terms[k]


@kernel
def _robot_means(a: np.ndarray, out: np.ndarray) -> None:
    for b in range(a.shape[0]):
        total = 0.0
        for i in range(a.shape[1]):
            total += a[b, i]
        out[b] = total / a.shape[1]


def robot_mean(a: np.ndarray) -> np.ndarray:
    """``(B,)`` mean over the robots of a ``(B, m)`` array (a joint reward or a term's
    share), summed in robot order; one compiled pass (numpy's ``mean(axis=1)`` reduces a
    short last axis row by row, ~30 ns a row). Keeps a float32/float64 dtype."""
    a = np.asarray(a)
    dtype = a.dtype if a.dtype in (np.float32, np.float64) else np.dtype(np.float64)
    out = np.empty(a.shape[0], dtype=dtype)
    _robot_means(np.ascontiguousarray(a), out)
    return out


def reward_terms(
    weights: RewardWeights,
    *,
    rho: np.ndarray,
    formation_error: np.ndarray,
    progress: np.ndarray,
    controls: np.ndarray,
    previous_controls: np.ndarray,
    obstacle_gap: np.ndarray | None,
    robot_gap: np.ndarray | None,
    intervention: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Every reward term, each ``(B, m)``, in the order of :data:`REWARD_TERMS`
    (:func:`robot_terms` per robot).

    Args:
        weights: Reward weights and scales.
        rho: ``(B, m)`` tracking errors after the step [m].
        formation_error: ``(B,)`` dimensionless formation error
            :math:`e = \\sqrt{F(x - x_0)/F_s}` after the step.
        progress: ``(B,)`` leader's distance this step over ``c0 * dt`` (in [0, 1]).
        controls: ``(B, m, 2)`` commanded controls of this step, normalised by the limits.
        previous_controls: ``(B, m, 2)`` those of the previous step (0 after a reset).
        obstacle_gap: ``(B, m)`` clearance from each robot's body to the nearest
            obstacle's surface [m] (negative: overlap), or ``None`` without obstacles.
        robot_gap: ``(B, m)`` gap between each robot's body and the nearest other
            robot's body [m], or ``None`` for a single robot.
        intervention: ``(B, m)`` norm of the safety filter's change to each robot's
            normalised controls, or ``None`` without a filter (0).
    """
    rho = np.asarray(rho)
    b, m = rho.shape
    dtype = rho.dtype if rho.dtype in (np.float32, np.float64) else np.dtype(np.float64)

    def f64(a, shape):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), shape))

    none = np.full((b, m), np.nan)
    out = np.empty((len(REWARD_TERMS), b, m))
    _terms_all(packed_weights(weights), f64(rho, (b, m)), f64(formation_error, (b,)),
               f64(progress, (b,)), f64(controls, (b, m, 2)), f64(previous_controls, (b, m, 2)),
               none if obstacle_gap is None else f64(obstacle_gap, (b, m)),
               none if robot_gap is None else f64(robot_gap, (b, m)),
               f64(0.0 if intervention is None else intervention, (b, m)), out)
    return {name: out[k].astype(dtype, copy=False) for k, name in enumerate(REWARD_TERMS)}
