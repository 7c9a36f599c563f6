"""Per-episode metrics: the one place where what is measured of an episode is defined.

Every metric is computed from one recorded episode (the arrays of
:data:`formation_envs.rollout.TRAJECTORY_ARRAYS`, ``T = steps + 1`` samples);
:data:`METRICS_DOC` holds the definitions that result files and
``docs/baselines.md`` show. :func:`paper_metrics` is the subset ``python -m
formation_envs`` prints beside the paper's figures, plus the paper's constants to read
them against. Aggregation over episodes (confidence intervals) lives with the
statistics in :mod:`baselines.stats`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .config import ScenarioConfig
from .rewards import effort_scale
from .rollout import Trajectory

#: ``metric -> definition [unit]``, in report order.
METRICS_DOC: dict[str, str] = {
    "return": "sum over steps of the mean-over-robots reward (the Gymnasium view's return) [1]",
    "mean_tracking_error": "mean of rho_i (robot to its virtual reference) over all samples "
                           "and robots [m]",
    "tail_tracking_error": "max of rho_i over the last half of the samples (T // 2 onwards) "
                           "and all robots [m]",
    "final_reference_formation_error": "F(x~_d) of the virtual references at the last sample [1]",
    "mean_robot_formation_error": "mean over samples of F(x - x0) of the robots [1]",
    "path_progress": "leader's path parameter over the path's end, s0 / L, at the last sample "
                     "(1 = finished) [1]",
    "time_to_finish": "time at which the leader reached the end of its path [s]; null if the "
                      "episode did not finish (time limit, or a collision with "
                      "terminate_on_collision)",
    "obstacle_collisions": "number of (step, robot) pairs after which the robot overlaps an "
                           "obstacle (clearance < 0); 0 without obstacles [count]",
    "min_obstacle_clearance": "min over samples and robots of the distance from the robot's "
                              "body to the nearest obstacle surface [m]; null without obstacles",
    "min_robot_separation": "min over samples and robots of the centre distance to the nearest "
                            "other robot [m]; null for a single robot",
    "control_effort": "mean over steps and robots of (v^2 + omega^2) / 2 of the applied controls "
                      "normalised by the limits (v / v_max, omega / omega_max) [1]",
    "steps": "environment steps in the episode [count]",
}
METRICS: tuple[str, ...] = tuple(METRICS_DOC)
#: Metrics where lower is better (for tables and plots).
LOWER_IS_BETTER = frozenset({
    "mean_tracking_error", "tail_tracking_error", "final_reference_formation_error",
    "mean_robot_formation_error", "time_to_finish", "obstacle_collisions", "control_effort",
})


def episode_metrics(
    arrays: Mapping[str, np.ndarray], config: ScenarioConfig, terminated_at: int | None
) -> dict[str, float | int | None]:
    """Every metric of :data:`METRICS_DOC` for one episode.

    Args:
        arrays: The episode's arrays by :data:`~formation_envs.rollout.TRAJECTORY_ARRAYS`
            name, ``T`` samples each (``clearance`` / ``separation`` may be absent).
        config: The scenario.
        terminated_at: Sample index at which the episode terminated, or ``None``.
    """
    rho = arrays["rho"]
    t = rho.shape[0]
    finished = terminated_at is not None and arrays["leader_s"][-1] >= config.path.length
    u = arrays["controls"][: t - 1] / effort_scale(config)
    clearance = arrays.get("clearance")
    if clearance is not None and not np.isfinite(clearance).any():
        clearance = None  # a drawn task without obstacles (procedural)
    separation = arrays.get("separation")
    return {
        "return": float(arrays["rewards"].mean(axis=1).sum()),
        "mean_tracking_error": float(rho.mean()),
        "tail_tracking_error": float(rho[t // 2:].max()),
        "final_reference_formation_error": float(arrays["F_refs"][-1]),
        "mean_robot_formation_error": float(arrays["F_robots"].mean()),
        "path_progress": float(min(arrays["leader_s"][-1] / config.path.length, 1.0)),
        "time_to_finish": float(terminated_at * config.dt) if finished else None,
        "obstacle_collisions": int((clearance[1:] < 0.0).sum()) if clearance is not None else 0,
        "min_obstacle_clearance": None if clearance is None else float(clearance.min()),
        "min_robot_separation": None if separation is None else float(separation.min()),
        "control_effort": float((0.5 * (u**2).sum(axis=-1)).mean()) if t > 1 else 0.0,
        "steps": int(t - 1),
    }


def paper_metrics(traj: Trajectory) -> dict[str, float | int | None]:
    """What the paper's figures show, for one expert trajectory: F of the references at
    the start and the end (Theorem II.1), the tail tracking error beside c0 / gamma
    (Theorem III.1), clearances, and how often the descent safeguard refined a step."""
    met = episode_metrics(traj.arrays(), traj.config, traj.terminated_at)
    g = traj.config.gains
    out: dict[str, float | int | None] = {
        "steps": met["steps"],
        "time_to_finish_s": met["time_to_finish"],
        "initial_F_refs": float(traj.F_refs[0]),
        "final_F_refs": met["final_reference_formation_error"],
        "final_F_robots": float(traj.F_robots[-1]),
        "tail_max_rho_m": met["tail_tracking_error"],
        "rho_bound_c0_over_gamma_m": g.c0 / g.gamma,
        "safeguard_refinements": traj.refinements,
    }
    if met["min_obstacle_clearance"] is not None:
        out["min_obstacle_clearance_m"] = met["min_obstacle_clearance"]
    if met["min_robot_separation"] is not None:
        out["min_robot_separation_m"] = met["min_robot_separation"]
    return out
