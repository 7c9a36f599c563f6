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

import math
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
    "boundary_violations": "iterations k = 0 .. T-2 at which any robot centre lies outside "
                           "the arena (config.arena); 0 without an arena; the Robotarium's "
                           "check, see rps_violations [count]",
    "collision_violations": "iterations k = 0 .. T-2 at which any pair of robot centres is "
                            "at most a body diameter (2 robot_radius) apart; see "
                            "rps_violations [count]",
    "actuator_violations": "iterations k = 0 .. T-2 whose controls ask any wheel for more "
                           "than wheel_speed_limit, |(2 v -/+ l omega) / (2 r)|; 0 without a "
                           "limit; see rps_violations [count]",
}
METRICS: tuple[str, ...] = tuple(METRICS_DOC)
#: Metrics where lower is better (for tables and plots).
LOWER_IS_BETTER = frozenset({
    "mean_tracking_error", "tail_tracking_error", "final_reference_formation_error",
    "mean_robot_formation_error", "time_to_finish", "obstacle_collisions", "control_effort",
    "boundary_violations", "collision_violations", "actuator_violations",
})
#: The Robotarium-style violation counts (:func:`rps_violations`). Result files written
#: before they existed lack them; readers show them as absent (``None`` / ``n/a``).
VIOLATION_METRICS: tuple[str, ...] = ("boundary_violations", "collision_violations",
                                      "actuator_violations")


def rps_violations(
    poses: np.ndarray,
    controls: np.ndarray,
    *,
    arena: tuple[float, float, float, float] | None,
    robot_diameter: float,
    wheel_radius: float,
    base_length: float,
    wheel_speed_limit: float,
) -> dict[str, int]:
    """Violation counts as the Robotarium's simulator checks them, per iteration.

    Iteration ``k = 0 .. T-2`` is the step from pose ``k`` to ``k + 1`` with the controls
    ``controls[k]`` (:attr:`formation_envs.rollout.Trajectory.controls`: applied from
    sample ``k`` to ``k + 1``); the last row of ``controls`` is not used. This is what
    ``rps.robotarium.Robotarium.step`` checks (``RobotariumABC._validate``), before it
    moves the robots, on the current poses and the velocities set for that step.

    Returns ``{"boundary_violations", "collision_violations", "actuator_violations"}``,
    each the number of *iterations* with

    * boundary: any robot centre outside ``[x_min, x_max] x [y_min, y_max]`` (strictly
      outside, as rps: a centre on the edge is inside); ``arena=None``: 0;
    * collision: any pair of robots whose centre distance is ``<= robot_diameter``
      (rps: ``<=``, so a pair exactly one diameter apart counts);
    * actuator: any wheel speed ``|(2 v - l omega) / (2 r)|`` (left) or
      ``|(2 v + l omega) / (2 r)|`` (right) ``> wheel_speed_limit`` (strictly above);
      ``wheel_speed_limit=inf``: 0.

    How rps's own counters differ (``Robotarium._errors`` after a run): its
    ``"actuator"`` is the same iteration count, but its ``"boundary"`` adds one per
    robot outside per iteration (robot-iterations) and its ``"collision"`` adds one per
    colliding pair per iteration (pair-iterations), so rps's numbers are ``>=`` these and
    equal them when at most one robot is outside / one pair collides at every iteration
    (always for one robot / two robots). rps's ``_validate`` also keeps its counts in a
    mutable default argument shared by every ``Robotarium`` of a process, so its counts
    are only per run in a fresh process. rps's arena is ``boundaries = [-1.6, -1, 3.2, 2]``
    (lower-left corner, width, height), i.e. ``arena = (-1.6, 1.6, -1.0, 1.0)``;
    ``robot_diameter = 0.11``, ``wheel_radius = 0.016``, ``base_length = 0.105``,
    ``wheel_speed_limit = 0.2 / 0.016``.

    Args:
        poses: ``(T, m, 3)`` poses (x [m], y [m], phi [rad]).
        controls: ``(T, m, 2)`` (or ``(T - 1, m, 2)``) controls (v [m/s], omega [rad/s]).
        arena: ``(x_min, x_max, y_min, y_max)`` [m], or ``None`` for no arena.
        robot_diameter: Centre distance at or below which two robots collide [m].
        wheel_radius: ``r`` [m].
        base_length: ``l``, the distance between the wheels [m].
        wheel_speed_limit: Largest wheel speed allowed [rad/s] (``inf``: none).
    """
    poses = np.asarray(poses, dtype=np.float64)
    controls = np.asarray(controls, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[-1] != 3:
        raise ValueError(f"poses: expected shape (T, m, 3), got {poses.shape}")
    n = max(poses.shape[0] - 1, 0)
    if controls.ndim != 3 or controls.shape[-1] != 2 or controls.shape[0] < n \
            or controls.shape[1] != poses.shape[1]:
        raise ValueError(f"controls: expected shape (T, m, 2) or (T - 1, m, 2) for poses "
                         f"{poses.shape}, got {controls.shape}")
    xy, u = poses[:n, :, :2], controls[:n]
    if arena is None:
        boundary = 0
    else:
        x_min, x_max, y_min, y_max = (float(a) for a in arena)
        x, y = xy[..., 0], xy[..., 1]
        outside = (x < x_min) | (x > x_max) | (y < y_min) | (y > y_max)
        boundary = int(outside.any(axis=1).sum())
    m = xy.shape[1]
    if m > 1 and n:
        i, j = np.triu_indices(m, k=1)
        dist = np.linalg.norm(xy[:, i] - xy[:, j], axis=-1)
        collision = int((dist <= robot_diameter).any(axis=1).sum())
    else:
        collision = 0
    if math.isinf(wheel_speed_limit) and wheel_speed_limit > 0:
        actuator = 0
    else:
        v, w = u[..., 0], u[..., 1]
        lw = base_length * w
        wheels = np.abs(np.stack([2.0 * v - lw, 2.0 * v + lw], axis=-1)) / (2.0 * wheel_radius)
        actuator = int((wheels > wheel_speed_limit).any(axis=(1, 2)).sum())
    return {"boundary_violations": boundary, "collision_violations": collision,
            "actuator_violations": actuator}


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
    violations = rps_violations(arrays["poses"], arrays["controls"], arena=config.arena,
                                robot_diameter=2.0 * config.robot_radius,
                                wheel_radius=config.wheel_radius,
                                base_length=config.base_length,
                                wheel_speed_limit=config.wheel_speed_limit)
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
        **violations,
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
