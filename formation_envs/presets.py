r"""Presets: a scenario's task refitted to a platform's robots and arena.

``scenarios.get(name, preset="robotarium")`` (and every environment constructor that
takes ``preset=``) returns the scenario rebuilt for the Robotarium's GRITSBot X robots,
with every number taken from the Robotarium's own simulator, ``rps``
(``rps/robotarium_abc.py``, :data:`ROBOTARIUM`):

* ``dt = 0.033`` s (``time_step``), robot diameter 0.11 m (``robot_diameter``);
* the box ``|v| <= 0.2`` m/s, ``|omega| <= 2 (r / d)(0.2 / r) = 3.64`` rad/s that
  ``set_velocities`` clamps to, inside which the wheel speeds
  :math:`|w_{l,r}| \le 0.2 / 0.016 = 12.5` rad/s (wheel radius :math:`r = 0.016` m,
  axle :math:`l = 0.105` m) make the feasible set the diamond
  :math:`|v| + (l/2)|\omega| \le 0.2` m/s;
* the arena :math:`x \in [-1.6, 1.6]`, :math:`y \in [-1, 1]` m as walls;
* collisions as ``rps`` counts them: centres at most one diameter apart;
* the barrier certificate on (``safety="barrier"``, rps's defaults: the arena as its
  boundary), as Robotarium experiments run; ``safety="none"`` turns it off. From the
  task's own starts the expert needs no filter; from starts drawn anywhere in the arena
  (rps's ``generate_initial_conditions``) it can drive two robots into each other, and the
  certificate prevents that.

The task is refitted by one similarity (:func:`robotarium`): scaled by :math:`k` and
centred so that the path, the team around it (its formation or its starts, whichever
reaches further) fit inside the arena with :data:`WALL_MARGIN` to spare, and the path
rebuilt as a :class:`~formation_envs.paths.WaypointPath` through :data:`PATH_SAMPLES`
points of the scaled path. Where that scale would bring the closest pair of the
formation under :data:`MIN_SPACING`, :math:`k` keeps that spacing instead and only the
longest prefix of the path that then fits is kept (obstacles beside the rest are left
out; the description says how much). The start noise scales too, capped so that no
start can begin in contact (:data:`START_GAP`). Lengths inside the laws scale with the
task (:math:`\alpha`, :math:`\alpha_0` by :math:`1/k`; :math:`\varepsilon`, the obstacle
activation distance and the reward's length scales by :math:`k`; the obstacle gain
:math:`\kappa` [m²/s] by :math:`k^2`; a rigid formation's weights by :math:`1/k^2`, so
:math:`\nabla F` scales like the positions), the leader's nominal speed becomes
:data:`LEADER_SPEED`, and velocity-like noise and drift scale with it.
The episode length keeps the scenario's ratio of time limit to nominal path time, and
never less than its time limit in seconds.

**procedural.** Its tasks are drawn at every reset, so the preset refits the generator
(:func:`robotarium_procedural`): every length it draws or uses scales by
:data:`PROCEDURAL_SCALE` :math:`k = 0.6` (the spacing ranges, which keeps the train split's
closest spacing at :data:`MIN_SPACING`, and the test split's by
:data:`PROCEDURAL_TEST_SPACING_SCALE`, 0.5, so that its formations fit; the obstacle radii;
its own length unit ``procedural.unit``; the curvatures by :math:`1/k`), the path length becomes
:data:`PROCEDURAL_PATH_LENGTH` (a paper-scale path scaled by 0.6 would not fit the arena
beside a formation), and the config's ``arena`` makes the generator reject every draw whose
path with the formation around it, starts and obstacles do not fit the arena with
``procedural.arena_margin`` (:data:`WALL_MARGIN`) to spare, and centre the others in it. The
laws and rewards scale by :math:`k` as above, and the time limit keeps the scenario's ratio
to the longest path's nominal time. Measured with ``benchmarks/procedural_expert.py
--preset robotarium`` (seeds 0-499 of each split, m = 4, the barrier on): the expert
finishes every draw with no violation as rps counts them; the smallest obstacle clearance
is 0.082 m (train) / 0.073 m (test), the smallest gap between robot bodies 0.127 m /
0.228 m; a reset rejects 8 (train) / 159 (test) draws on average (at most 45 / 1203).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from . import formations as fm
from . import paths
from .config import PRESETS, ScenarioConfig, SplitRanges
from .validation import as_tuple

#: The Robotarium's constants, as ``rps`` (``robotarium_abc.RobotariumABC.__init__``) sets them.
ROBOTARIUM: Mapping[str, Any] = MappingProxyType({
    "time_step": 0.033,  # [s]
    "robot_diameter": 0.11,  # [m]
    "wheel_radius": 0.016,  # [m]
    "base_length": 0.105,  # [m]
    "max_linear_velocity": 0.2,  # [m/s]
    # 2 (wheel_radius / robot_diameter)(max_linear_velocity / wheel_radius) [rad/s]
    "max_angular_velocity": 2 * (0.016 / 0.11) * (0.2 / 0.016),
    "max_wheel_velocity": 0.2 / 0.016,  # [rad/s]
    "boundaries": (-1.6, -1.0, 3.2, 2.0),  # lower-left corner, width, height [m]
})
#: The arena as ``(x_min, x_max, y_min, y_max)`` [m].
ARENA: tuple[float, float, float, float] = (-1.6, 1.6, -1.0, 1.0)

#: Closest target distance between two robots after refitting [m] (about 2.7 diameters).
MIN_SPACING = 0.3
#: Space kept between the refitted task (path, formation around it, starts) and the walls [m].
WALL_MARGIN = 0.15
#: Clearance every start keeps, after the worst start noise, from a collision, an obstacle
#: and the walls [m].
START_GAP = 0.02
#: The leader's nominal speed :math:`c_0` on the Robotarium [m/s]: a quarter of the robots'
#: top speed, the paper-scale scenarios' ratio (0.3 of 2 m/s) with room to catch up.
LEADER_SPEED = 0.05
#: Points of the scaled path that the refitted waypoint spline passes through.
PATH_SAMPLES = 61
#: Samples of the path that the fit and the prefix search look at.
FINE_SAMPLES = 801
#: A prefix shorter than 1/MIN_PREFIX of the path is refused.
MIN_PREFIX = 5
#: The scale :math:`k` of the ``procedural`` generator's lengths under the preset: the train
#: split's closest spacing, 0.5 m, becomes :data:`MIN_SPACING`.
PROCEDURAL_SCALE = 0.6
#: The ``procedural`` path lengths under the preset [m] (the paper-scale 4-7 m scaled by
#: :data:`PROCEDURAL_SCALE` would leave no room beside the formation).
PROCEDURAL_PATH_LENGTH = (1.2, 2.4)
#: The scale of the test split's spacings under the preset: 1.0-1.2 m becomes 0.5-0.6 m
#: (at :data:`PROCEDURAL_SCALE`, 0.6-0.72 m formations fit the arena in about 1 draw of 190).
PROCEDURAL_TEST_SPACING_SCALE = 0.5
#: Draws per reset under the preset (most paths and headings do not fit the arena).
PROCEDURAL_TRIES = 5000


def _closest_pair(points: np.ndarray) -> float:
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    return float(d[~np.eye(len(points), dtype=bool)].min()) if len(points) > 1 else math.inf


def _formation_geometry(formation: fm.Formation) -> tuple[float, float]:
    """``(closest target pair distance, largest distance from the leader)`` [m]."""
    if isinstance(formation, fm.OffsetFormation):
        a = np.asarray(formation.offsets)
        return _closest_pair(a), float(np.linalg.norm(a, axis=1).max())
    if isinstance(formation, fm.RigidFormation):
        d, w = np.asarray(formation.distances), np.asarray(formation.weights)
        known = (w > 0) & ~np.eye(formation.m, dtype=bool)
        closest = float(d[known].min()) if known.any() else math.inf
        lead = np.asarray(formation.leader_distances)
        reach = float(lead.max()) if np.any(np.asarray(formation.leader_weights) > 0) \
            else float(d.max())
        return closest, reach
    raise ValueError(f"preset: cannot refit a {type(formation).__name__} (only rigid and offset "
                     "formations have a known scale); build the task in arena units instead")


def _scaled_formation(formation: fm.Formation, k: float) -> fm.Formation:
    """The formation scaled by ``k`` in every length, with :math:`\\nabla F` scaling like
    the positions (rigid weights over :math:`k^2`)."""
    if isinstance(formation, fm.OffsetFormation):
        return fm.OffsetFormation(offsets=as_tuple(np.asarray(formation.offsets) * k),
                                  weights=formation.weights)
    assert isinstance(formation, fm.RigidFormation)
    return fm.RigidFormation(
        distances=as_tuple(np.asarray(formation.distances) * k),
        weights=as_tuple(np.asarray(formation.weights) / k**2),
        leader_distances=as_tuple(np.asarray(formation.leader_distances) * k),
        leader_weights=as_tuple(np.asarray(formation.leader_weights) / k**2),
    )


def robotarium(config: ScenarioConfig) -> ScenarioConfig:
    """``config``'s task refitted to the Robotarium (module docstring), validated.

    Raises:
        ValueError: a formation without a known scale, a procedural config, or a task
            that cannot fit the arena.
    """
    if config.procedural is not None:
        return robotarium_procedural(config)
    closest, reach = _formation_geometry(config.formation)
    s = np.linspace(0.0, config.path.length, FINE_SAMPLES)
    p0 = config.path.evaluate(s, order=0)[0]
    starts = np.asarray(config.initial_poses)
    x0, x1, y0, y1 = ARENA
    room = np.array([x1 - x0, y1 - y0]) - 2.0 * WALL_MARGIN

    def box(n: int) -> tuple[np.ndarray, np.ndarray]:
        """The bounding box of the path's first ``n`` samples with the formation around
        them, and the starts [m]."""
        lo = np.minimum(p0[:n].min(axis=0) - reach, starts[:, :2].min(axis=0))
        hi = np.maximum(p0[:n].max(axis=0) + reach, starts[:, :2].max(axis=0))
        return lo, hi

    def scale_for(n: int) -> float:
        """The largest scale (at most 1) at which :func:`box` of ``n`` samples fits."""
        lo, hi = box(n)
        return min(float(np.min(room / (hi - lo))), 1.0)

    # one similarity for the whole task; where the whole path at that scale would put the
    # closest pair under MIN_SPACING, the scale that keeps it and the longest path prefix
    # that then fits (obstacles beyond the prefix are left out)
    k = scale_for(FINE_SAMPLES)
    k_min = MIN_SPACING / closest if math.isfinite(closest) else 0.0
    n = FINE_SAMPLES
    if k < k_min:
        k = k_min
        fits = [n for n in range(2, FINE_SAMPLES + 1) if scale_for(n) >= k]
        n = fits[-1] if fits else 0
        if n * MIN_PREFIX < FINE_SAMPLES:
            raise ValueError(
                f"preset: {config.name!r} does not fit the Robotarium arena: with its closest "
                f"pair {MIN_SPACING} m apart, less than 1/{MIN_PREFIX} of its path fits")
    keep = p0[:n]
    centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
    shift = centre - k * 0.5 * np.add(*box(n))
    resampled = config.path.evaluate(np.linspace(0.0, s[n - 1], PATH_SAMPLES), order=0)[0]
    waypoints = k * resampled + shift
    new_starts = np.column_stack([k * starts[:, :2] + shift, starts[:, 2]])
    obstacles = np.asarray(config.obstacles, dtype=np.float64).reshape(-1, 3)
    if len(obstacles):  # those beside the kept part of the path
        near = np.argmin(np.linalg.norm(obstacles[:, None, :2] - p0[None], axis=-1), axis=1)
        obstacles = np.column_stack([k * obstacles[:, :2] + shift, k * obstacles[:, 2]])
        obstacles = obstacles[near < n - 1]
    kept = s[n - 1] / config.path.length  # the share of the path kept
    noise = _start_noise(config.init_position_noise * k, new_starts, obstacles,
                         config.obstacle_jitter * k)
    duration = config.max_cycles * config.dt * (k * _arc_length(keep) / LEADER_SPEED) / (
        _arc_length(p0) / config.gains.c0)
    return _robotarium_laws(
        config, k, duration,
        path=paths.WaypointPath(waypoints=as_tuple(waypoints)),
        formation=_scaled_formation(config.formation, k),
        initial_poses=as_tuple(new_starts),
        obstacles=as_tuple(obstacles) if len(obstacles) else (),
        init_position_noise=noise,
        obstacle_jitter=config.obstacle_jitter * k,
        description=f"{config.description} Refitted to the Robotarium: scaled by {k:.3g}"
                    + ("." if n == FINE_SAMPLES else f", the first {100 * kept:.0f} % of the path."),
    )


def _robotarium_laws(config: ScenarioConfig, k: float, duration: float,
                     **task: Any) -> ScenarioConfig:
    """``config`` with the Robotarium's robots, arena and barrier, its laws and rewards
    scaled by ``k`` (module docstring), an episode of at least ``duration`` [s] (and of its
    own time limit in seconds), and the refitted ``task`` fields."""
    g = config.gains
    speed = LEADER_SPEED / g.c0  # velocity-like quantities follow the leader's speed
    rewards = config.rewards
    return dataclasses.replace(
        config,
        gains=dataclasses.replace(g, c0=LEADER_SPEED, alpha=g.alpha / k,
                                  alpha0=g.alpha0 / k, eps=g.eps * k),
        dt=ROBOTARIUM["time_step"],
        max_cycles=math.ceil(max(duration, config.max_cycles * config.dt)
                             / ROBOTARIUM["time_step"]),
        v_max=ROBOTARIUM["max_linear_velocity"],
        omega_max=ROBOTARIUM["max_angular_velocity"],
        wheel_speed_limit=ROBOTARIUM["max_wheel_velocity"],
        wheel_radius=ROBOTARIUM["wheel_radius"],
        base_length=ROBOTARIUM["base_length"],
        robot_radius=0.5 * ROBOTARIUM["robot_diameter"],
        arena=ARENA,
        safety="barrier",
        obstacle_activation=config.obstacle_activation * k,
        obstacle_gain=config.obstacle_gain * k**2,
        noise=dataclasses.replace(config.noise, position=config.noise.position * k,
                                  speed=config.noise.speed * speed),
        disturbance=(config.disturbance[0] * speed, config.disturbance[1] * speed),
        rewards=dataclasses.replace(rewards, tracking_scale=rewards.tracking_scale * k,
                                    tracking_far_scale=rewards.tracking_far_scale * k,
                                    safety_distance=rewards.safety_distance * k),
        preset="robotarium",
        **task,
    )


def robotarium_procedural(config: ScenarioConfig) -> ScenarioConfig:
    """The ``procedural`` config ``config`` refitted to the Robotarium (module docstring):
    its generator's lengths scaled by :data:`PROCEDURAL_SCALE`, its paths
    :data:`PROCEDURAL_PATH_LENGTH` long, every draw fitted into the arena."""
    k, spec = PROCEDURAL_SCALE, config.procedural

    def scaled(ranges: SplitRanges, k_spacing: float = k) -> SplitRanges:
        return SplitRanges(spacing=(k_spacing * ranges.spacing[0], k_spacing * ranges.spacing[1]),
                           curvature=(ranges.curvature[0] / k, ranges.curvature[1] / k),
                           obstacle_radius=(k * ranges.obstacle_radius[0],
                                            k * ranges.obstacle_radius[1]))

    new_spec = dataclasses.replace(
        spec, unit=spec.unit * k, path_length=PROCEDURAL_PATH_LENGTH, train=scaled(spec.train),
        test=scaled(spec.test, PROCEDURAL_TEST_SPACING_SCALE), arena_margin=WALL_MARGIN,
        max_tries=max(spec.max_tries, PROCEDURAL_TRIES))
    # the time limit keeps the ratio to the longest path's nominal time
    duration = (config.max_cycles * config.dt * (PROCEDURAL_PATH_LENGTH[1] / LEADER_SPEED)
                / (spec.path_length[1] / config.gains.c0))
    starts = np.asarray(config.initial_poses)  # the placeholder task, scaled around the origin
    length = float(np.mean(PROCEDURAL_PATH_LENGTH))
    observation = dataclasses.replace(config.observation,
                                      max_obstacle_radius=new_spec.radius_bound)
    return _robotarium_laws(
        config, k, duration,
        procedural=new_spec,
        path=paths.StraightPath(length=length, start=(-0.5 * length, 0.0)),
        formation=_scaled_formation(config.formation, k),
        initial_poses=as_tuple(np.column_stack([k * starts[:, :2] - [0.5 * length, 0.0],
                                                starts[:, 2]])),
        init_position_noise=config.init_position_noise * k,
        observation=observation,
        description=f"{config.description} Refitted to the Robotarium: the generator's "
                    f"lengths scaled by {k:g}, paths {PROCEDURAL_PATH_LENGTH[0]:g}-"
                    f"{PROCEDURAL_PATH_LENGTH[1]:g} m, every task fitted into the arena.",
    )


def _start_noise(noise: float, starts: np.ndarray, obstacles: np.ndarray,
                 jitter: float = 0.0) -> float:
    """The start noise [m] at the formation's scale, capped so that no draw starts a robot
    within :data:`START_GAP` of a collision (centres one diameter apart, as ``rps``
    counts), of an obstacle (moved by up to ``jitter`` [m] per axis), or of a wall."""
    diameter = ROBOTARIUM["robot_diameter"]
    caps = [noise]
    if len(starts) > 1:  # two starts move towards each other by at most 2 sqrt(2) noise
        caps.append((_closest_pair(starts[:, :2]) - diameter - START_GAP) / (2.0 * math.sqrt(2.0)))
    if len(obstacles):
        d = np.linalg.norm(starts[:, None, :2] - obstacles[None, :, :2], axis=-1) - obstacles[:, 2]
        caps.append((float(d.min()) - 0.5 * diameter - START_GAP) / math.sqrt(2.0) - jitter)
    x0, x1, y0, y1 = ARENA
    walls = np.minimum.reduce([starts[:, 0] - x0, x1 - starts[:, 0], starts[:, 1] - y0,
                               y1 - starts[:, 1]])
    caps.append(float(walls.min()) - START_GAP)
    return max(min(caps), 0.0)


def _arc_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def apply(config: ScenarioConfig, preset: str | None) -> ScenarioConfig:
    """``config`` under ``preset`` (``None``: unchanged).

    Raises:
        ValueError: an unknown preset (the message names the known ones).
    """
    if preset is None:
        return config
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ValueError(f"preset: unknown preset {preset!r}; known: {', '.join(PRESETS)} "
                         "(or None)")
    return robotarium(config)
