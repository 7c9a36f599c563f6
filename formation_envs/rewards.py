r"""Named per-robot reward terms: bounded, scale-free (weights and scales in
:class:`~formation_envs.config.RewardWeights`, whose docstring has the table).

Every term is a weight times a dimensionless value in :math:`[-1, 0]` (penalties) or
:math:`[0, 1]` (``progress``), so one robot's reward per step always lies in
``RewardWeights.bounds()``. Errors are mapped through the saturating
:func:`saturate`, :math:`x \mapsto x/(1+x)`, which is linear near 0 (precision at
the paper's scale still pays) and tends to 1 for large errors.
"""

from __future__ import annotations

import math

import numpy as np

from .config import RewardWeights, ScenarioConfig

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
)


def effort_scale(config: ScenarioConfig) -> np.ndarray:
    """``(2,)`` normalisation of the controls in the ``control`` / ``smoothness`` terms and
    the effort metric: ``(v_max, omega_max)``, with 1 in place of an unlimited control."""
    return np.array([x if math.isfinite(x) else 1.0 for x in (config.v_max, config.omega_max)])


def saturate(x: np.ndarray) -> np.ndarray:
    r""":math:`x/(1+x)` for :math:`x \ge 0`: 0 at 0, slope 1 there, below 1 everywhere."""
    return x / (1.0 + x)


def margin_violation(gap: np.ndarray, safety_distance: float) -> np.ndarray:
    r""":math:`\min(1, \max(0, 1 - g/d_s))`: 0 beyond the safety distance, 1 at contact."""
    return np.clip(1.0 - gap * (1.0 / safety_distance), 0.0, 1.0)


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
) -> dict[str, np.ndarray]:
    """Every reward term, each ``(B, m)``, in the order of :data:`REWARD_TERMS`.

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
    """
    b, m = rho.shape
    dtype = rho.dtype.type
    zeros = np.zeros((b, m), dtype=rho.dtype)
    u = np.clip(controls, -1.0, 1.0)
    du = u - np.clip(previous_controls, -1.0, 1.0)
    effort = np.minimum(0.5 * (u[..., 0] ** 2 + u[..., 1] ** 2), 1.0)
    jerk = np.minimum((du[..., 0] ** 2 + du[..., 1] ** 2) * 0.125, 1.0)
    shared = np.ones((1, m), dtype=rho.dtype)
    terms = {
        "tracking": dtype(-weights.tracking) * saturate(rho * (1.0 / weights.tracking_scale)),
        "formation": dtype(-weights.formation) * saturate(formation_error)[:, None] * shared,
        "progress": dtype(weights.progress) * np.clip(progress, 0.0, 1.0)[:, None] * shared,
        "control": dtype(-weights.control) * effort,
        "smoothness": dtype(-weights.smoothness) * jerk,
    }
    for name, gap in (("obstacle", obstacle_gap), ("robot", robot_gap)):
        if gap is None:
            terms[f"{name}_margin"] = zeros
            terms[f"{name}_collision"] = zeros.copy()
            continue
        terms[f"{name}_margin"] = dtype(-getattr(weights, f"{name}_margin")) * margin_violation(
            gap, weights.safety_distance)
        terms[f"{name}_collision"] = (gap < 0.0) * dtype(-getattr(weights, f"{name}_collision"))
    return {name: terms[name].astype(rho.dtype, copy=False) for name in REWARD_TERMS}
