"""Per-episode evaluation metrics, their definitions, and their aggregation.

Every metric is computed from one recorded episode (the arrays of
:data:`formation_envs.rollout.TRAJECTORY_ARRAYS`, ``T = steps + 1`` samples);
:data:`METRICS_DOC` holds the definitions that result files and
``docs/baselines.md`` show.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from formation_envs.config import ScenarioConfig
from formation_envs.rewards import effort_scale

from .stats import summarize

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


def aggregate(per_episode: Sequence[Mapping[str, float | int | None]]) -> dict[str, dict]:
    """Mean, std and 95% t-interval of every metric over episodes (nulls left out).

    Besides the metrics, ``finish_rate`` summarises the fraction of episodes
    that finished (``time_to_finish`` not null).
    """
    out = {name: summarize([ep[name] for ep in per_episode]) for name in METRICS}
    out["finish_rate"] = summarize([float(ep["time_to_finish"] is not None) for ep in per_episode])
    return out
