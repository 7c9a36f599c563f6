"""Named per-robot reward terms (weights in :class:`~formation_envs.config.RewardWeights`)."""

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
    "obstacle_collision",
    "robot_collision",
)


def effort_scale(config: ScenarioConfig) -> np.ndarray:
    """``(2,)`` normalisation of the controls in the ``control`` term and the effort metric:
    ``(v_max, omega_max)``, with 1 in place of an unlimited control."""
    return np.array([x if math.isfinite(x) else 1.0 for x in (config.v_max, config.omega_max)])


def reward_terms(
    weights: RewardWeights,
    *,
    rho: np.ndarray,
    formation_error: np.ndarray,
    progress: np.ndarray,
    effort: np.ndarray,
    obstacle_hit: np.ndarray,
    robot_hit: np.ndarray,
) -> dict[str, np.ndarray]:
    """Every reward term, each ``(B, m)``.

    Args:
        weights: Reward weights.
        rho: ``(B, m)`` tracking errors after the step [m].
        formation_error: ``(B,)`` F(x - x0) of the robots after the step.
        progress: ``(B,)`` leader's distance this step over ``c0 * dt`` (in [0, 1]).
        effort: ``(B, m)`` ``(v̂² + ω̂²)/2`` of the applied, normalised controls.
        obstacle_hit: ``(B, m)`` bool, robot overlaps an obstacle.
        robot_hit: ``(B, m)`` bool, robot overlaps another robot.
    """
    shape = rho.shape
    return {
        "tracking": -weights.tracking * rho,
        "formation": np.repeat(-weights.formation * formation_error[:, None], shape[1], axis=1),
        "progress": np.repeat(weights.progress * progress[:, None], shape[1], axis=1),
        "control": -weights.control * effort,
        "obstacle_collision": obstacle_hit * rho.dtype.type(-weights.obstacle_collision),
        "robot_collision": robot_hit * rho.dtype.type(-weights.robot_collision),
    }
