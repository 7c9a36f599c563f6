r"""The ``procedural`` scenario: a new task for every env at every reset.

Every reset of an env draws, from that env's own generator (so the same seed gives
the same task in every view):

* a **path** from :mod:`~formation_envs.paths`: its kind (``straight``, ``sine``,
  ``arc`` (a :class:`~formation_envs.paths.CirclePath` piece), ``lemniscate`` or
  ``waypoints``), its length along the curve :math:`\ell \in` ``path_length`` [m], its
  heading (any) and its largest curvature :math:`\kappa_{max}` [1/m] from the split's
  ``curvature`` range (sine: amplitude :math:`A = \kappa/k^2` for a wavelength
  :math:`2\pi/k \in [3, 6]` m; arc: radius :math:`1/\kappa`; lemniscate: size
  :math:`1/\kappa`; waypoints: 3-5 points zig-zagging sideways, scaled until the spline's
  :math:`\kappa_{max}` is the drawn one; arcs and lemniscates use
  :math:`\max(\kappa, 0.05)`, a straight path has :math:`\kappa = 0`);
* a **rigid formation** (:func:`~formation_envs.formations.shape_points` of a random
  ``shapes`` kind, spacing from the split's ``spacing`` range [m], every point jittered
  by up to ``jitter`` times the spacing per axis, then
  :func:`~formation_envs.formations.rigid_with_stiffness`);
* **start poses**: the shape grown by 1.1-1.3, turned by ±0.3 rad from the path's initial
  heading, jittered ±0.1 m, around the path's start; headings along the path ±0.4 rad
  (the config's ``init_position_noise`` / ``init_heading_noise`` are then drawn on top
  by :class:`~formation_envs.sim.FormationSim`'s reset, as in every scenario);
* **0 to max_obstacles obstacles**, radii from the split's ``obstacle_radius`` range
  [m], centred on or beside the path (at a random point of it, up to 1 m before its end,
  offset sideways by up to the formation's radius + the obstacle's radius + the
  avoidance's activation distance): on the leader's path, inside the formation or
  beside it.

The task is an ordinary validated :class:`~formation_envs.config.ScenarioConfig`
(``sim.tasks[b]``), and it runs in the one simulator: at a reset
:class:`~formation_envs.sim.FormationSim` writes each env's drawn task into that env's
rows of its kernel tables, so a batch holds ``B`` different tasks stepped by one
compiled call. This module only draws tasks (the draws and the rejection rules). The
observation shapes never change: ``m - 1`` neighbour slots, ``max_obstacles`` obstacle
slots (empty ones flagged absent) and one ``observation.max_obstacle_radius`` (the
largest radius either split draws).

**Held-out test split.** ``scenarios.get("procedural", split="test")`` draws from
ranges disjoint from the train split's (checked when a :class:`ProceduralSpec` is
built, so overrides cannot make them overlap), which the train split never produces:

=====================  =====================  =====================
quantity               train                  test
=====================  =====================  =====================
formation spacing      0.5-0.75 m             1.0-1.2 m
path curvature         0-0.45 1/m             0.55-0.9 1/m (never straight)
obstacle radius        0.15-0.3 m             0.32-0.42 m
=====================  =====================  =====================

and adds the fixed scenarios' held-out conditions
(:data:`~formation_envs.scenarios.TEST_CONDITIONS`: headings anywhere, ±0.25 m start
spread, measurement and actuation noise, a constant drift).

**Rejection.** A draw the expert might not solve is rejected and redrawn (at most
``max_tries`` times, then :class:`ValueError`), by cheap geometric rules:

* robots start at least :math:`2r + 2\sqrt2\,n_p` + 0.1 m apart (:math:`r` the
  robot radius, :math:`n_p` the start noise): no collision even after the worst noise;
* every obstacle's surface is at least :math:`r + \sqrt2\,n_p` + the activation
  distance from every start position (the avoidance is not active at the start), at
  least the formation's radius + :math:`r` + 0.3 m from the path's end, and at least
  ``OBSTACLE_GAP`` from every other obstacle's surface (no narrow passages);
* no robot's reference track (the path shifted by the robot's place in the formation,
  the formation turned by up to ``TRACK_TURN`` either way from its start) comes within
  :math:`r` + ``TRACK_MARGIN`` of an obstacle's surface: the references never lead a
  robot into an obstacle, so the reactive avoidance only has to keep robots off the
  obstacles they pass, never to get them around one that blocks their reference (where
  it can trap a robot, which then races back at full speed, too fast to turn away from
  the obstacle or its neighbours: without this rule 1.3 % (train) and 2.7 % (test) of
  150 draws each ended in a collision with radii of at most 0.3 m, and 44 % of 50 test
  draws with the test split's radii);
* the path's measured :math:`\kappa_{max}` lies in the split's range.

Measured with ``benchmarks/procedural_expert.py`` (seeds 0-499 of each split): the
expert finishes 500 of 500 draws on both splits (the leader reaches the path's end
before ``max_cycles``) with no collision; the smallest obstacle clearance is 0.17 m
(train) / 0.15 m (test), the smallest gap between robot bodies 0.30 m / 0.43 m; a
reset rejects 0.24 (train) / 0.78 (test) draws on average (at most 8).
``tests/test_procedural.py`` checks 12 draws per split (500 with ``-m slow``).

**Speed.** Stepping is the fixed scenarios' speed (one kernel call over the batch;
``benchmarks/bench_envs.py`` measures procedural against ``column_obstacles`` at
``B = 1024``). Drawing is Python: about 5-6 ms per task (paths sampled for their
curvature, the rejection rules, the validated config), which a reset of many envs pays
per env.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import formations as fm
from . import paths
from . import validation as val
from .config import (
    PATH_KINDS,
    RANGE_LIMITS,
    SHAPE_KINDS,
    SPLITS,
    TEST_CONDITIONS,
    ObservationConfig,
    ProceduralSpec,
    ScenarioConfig,
    SplitRanges,
    _replace,
    with_overrides,
)

#: Smallest surface-to-surface distance between two obstacles [m].
OBSTACLE_GAP = 1.0
#: Config fields the generator draws (refused as overrides of the ``procedural`` scenario).
DRAWN_FIELDS: tuple[str, ...] = ("formation", "path", "initial_poses", "obstacles")
#: Samples used to measure a path's length and curvature.
PATH_SAMPLES = 2049
#: Smallest curvature used for arcs and lemniscates (a radius of at most 20 m) [1/m].
MIN_ROUND_CURVATURE = 0.05
#: Placement attempts per obstacle before the whole task is redrawn.
OBSTACLE_TRIES = 20
#: Smallest clearance of every robot's reference track from an obstacle's surface [m]
#: (beyond the robot radius), and the formation turns the tracks are checked for [rad].
TRACK_MARGIN = 0.1
TRACK_TURN = 0.3

@dataclass(frozen=True)
class TaskParams:
    """The drawn parameters of one task (for analysis and tests).

    Attributes:
        split: The split it was drawn for.
        path_kind: One of :data:`PATH_KINDS`.
        path_length: Length along the curve [m].
        curvature: Measured largest curvature of the path [1/m].
        shape: One of :data:`SHAPE_KINDS`.
        spacing: Nominal spacing of the shape [m].
        jitter: Relative jitter of the shape points.
        obstacle_radii: Radii of the obstacles [m].
        rejections: Draws rejected before this one.
    """

    split: str
    path_kind: str
    path_length: float
    curvature: float
    shape: str
    spacing: float
    jitter: float
    obstacle_radii: tuple[float, ...]
    rejections: int


# ----------------------------------------------------------------------------------------------
# Drawing one task
# ----------------------------------------------------------------------------------------------


def path_geometry(path: paths.Path, n: int = PATH_SAMPLES) -> tuple[np.ndarray, np.ndarray,
                                                                      np.ndarray]:
    r"""``(s, cumulative length [m], curvature [1/m])`` on ``n`` samples of ``[0, L]``;
    curvature :math:`\kappa = |p' \times p''| / \lVert p'\rVert^3`."""
    s = np.linspace(0.0, path.length, n)
    _, d1, d2 = path.evaluate(s, order=2)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s))])
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
    return s, cum, kappa


def max_curvature(path: paths.Path) -> float:
    """The path's largest curvature on a dense sample [1/m]."""
    return float(path_geometry(path)[2].max())


def _cut(path: paths.Path, length: float) -> float:
    """The parameter at which ``path`` has covered ``length`` [m] along the curve."""
    s, cum, _ = path_geometry(path)
    if cum[-1] < length:
        raise ValueError("path: probe too short")  # internal: probes are long enough
    return float(np.interp(length, cum, s))


def _draw_path(kind: str, length: float, kappa: float, rng: np.random.Generator) -> paths.Path:
    """A path of ``kind`` from the origin, ``length`` [m] long, largest curvature ``kappa``."""
    heading = float(rng.uniform(-math.pi, math.pi))
    if kind == "straight":
        return paths.StraightPath(length=length, heading=heading)
    if kind == "sine":
        wavelength = float(rng.uniform(3.0, 6.0))
        k = 2.0 * math.pi / wavelength
        amplitude = float(rng.choice([-1.0, 1.0])) * kappa / k**2
        probe = paths.SinePath(amplitude=amplitude, wavelength=wavelength, length=length,
                               heading=heading)
        return dataclasses.replace(probe, length=_cut(probe, length))
    if kind == "arc":
        radius = 1.0 / max(kappa, MIN_ROUND_CURVATURE)
        clockwise = bool(rng.integers(2))
        start_angle = heading + (math.pi / 2 if clockwise else -math.pi / 2)
        centre = (-radius * math.cos(start_angle), -radius * math.sin(start_angle))
        return paths.CirclePath(radius=radius, center=centre, laps=length / (2 * math.pi * radius),
                                start_angle=start_angle, clockwise=clockwise)
    if kind == "lemniscate":
        size = 1.0 / max(kappa, MIN_ROUND_CURVATURE)
        # one loop of the eight is longer than 4 * size (it spans 2 * size twice)
        probe = paths.LemniscatePath(size=size, laps=length / (4.0 * size) + 0.5,
                                     heading=heading - math.pi / 4)
        return dataclasses.replace(probe, laps=_cut(probe, length) / (2 * math.pi))
    if kind == "waypoints":
        n = int(rng.integers(3, 6))
        # zig-zag offsets (alternating sides), so that growing them bends the spline more
        sides = float(rng.choice([-1.0, 1.0])) * (-1.0) ** np.arange(n - 1)
        lateral = np.concatenate([[0.0], sides * rng.uniform(0.4, 1.0, n - 1)])
        rot = np.array([[math.cos(heading), -math.sin(heading)],
                        [math.sin(heading), math.cos(heading)]])

        def build(amp: float, scale: float = 1.0) -> paths.WaypointPath:
            pts = np.column_stack([np.linspace(0.0, 1.0, n), amp * lateral]) * scale
            return paths.WaypointPath(waypoints=val.as_tuple(pts @ rot.T))

        # kappa_max * length does not change when the path is scaled: find the offsets that
        # give kappa * length on a unit chord (fixed-point steps, kappa_max ~ offsets), then
        # scale the path to the length
        target, amp = kappa * length, kappa * length / (4.0 * (n - 1) ** 2)
        for _ in range(8):
            _, cum, kap = path_geometry(build(amp))
            got = kap.max() * cum[-1]
            if target == 0.0 or got <= 0.0 or abs(got / target - 1.0) < 1e-3:
                break
            amp *= target / got
        return build(amp, length / cum[-1])
    raise ValueError(f"procedural.path_kinds: unknown kind {kind!r}")  # pragma: no cover


def _unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def draw_task(template: ScenarioConfig, rng: np.random.Generator) -> tuple[ScenarioConfig,
                                                                          TaskParams]:
    """Draw one task of ``template``'s procedural spec and split from ``rng``.

    Returns:
        The task (an ordinary config: ``procedural = None``) and its drawn parameters.

    Raises:
        ValueError: no draw passed the rejection rules in ``spec.max_tries`` tries.
    """
    spec: ProceduralSpec = template.procedural
    ranges = spec.ranges(template.split)
    m, r_robot = spec.m, template.robot_radius
    noise = math.sqrt(2.0) * template.init_position_noise
    kinds = [k for k in spec.path_kinds if k != "straight" or ranges.curvature[0] == 0.0]
    reason = ""
    for attempt in range(spec.max_tries):
        # -- path
        kind = kinds[int(rng.integers(len(kinds)))]
        length = float(rng.uniform(*spec.path_length))
        kappa = 0.0 if kind == "straight" else float(rng.uniform(*ranges.curvature))
        if kind in ("arc", "lemniscate"):
            kappa = max(kappa, min(MIN_ROUND_CURVATURE, ranges.curvature[1]))
        path = _draw_path(kind, length, kappa, rng)
        s, cum, kap = path_geometry(path)
        measured = float(kap.max())
        lo, hi = ranges.curvature
        # -- formation
        shape = spec.shapes[int(rng.integers(len(spec.shapes)))]
        spacing = float(rng.uniform(*ranges.spacing))
        jitter = float(rng.uniform(0.0, spec.jitter))
        pts = fm.shape_points(shape, m, spacing)
        pts = pts + rng.uniform(-1.0, 1.0, pts.shape) * jitter * spacing
        pts -= pts.mean(axis=0)
        # -- start poses
        p0, dp0 = (a[0] for a in path.evaluate(np.zeros(1), order=1)[:2])
        heading0 = math.atan2(dp0[1], dp0[0])
        turn = heading0 + float(rng.uniform(-0.3, 0.3))
        rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
        xy = float(rng.uniform(1.1, 1.3)) * pts @ rot.T + p0 + rng.uniform(-0.1, 0.1, (m, 2))
        phi = heading0 + rng.uniform(-0.4, 0.4, m)
        # -- obstacles
        n_obs = int(rng.integers(spec.max_obstacles + 1))
        radii = rng.uniform(*ranges.obstacle_radius, n_obs)
        if not (lo <= measured <= hi):
            reason = f"path curvature {measured:.3g} outside {ranges.curvature}"
            continue
        gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1)[np.triu_indices(m, 1)]
        need = 2.0 * r_robot + 2.0 * noise + 0.1
        if gaps.min() < need:
            reason = f"robots start {gaps.min():.3g} m apart (< {need:.3g} m)"
            continue
        obstacles = _place_obstacles(path, s, cum, xy, pts @ rot.T, radii, template, noise, rng)
        if obstacles is None:
            reason = "no room for the obstacles"
            continue
        try:
            task = dataclasses.replace(
                template, formation=fm.rigid_with_stiffness(pts), path=path,
                initial_poses=val.as_tuple(np.column_stack([xy, phi])),
                obstacles=val.as_tuple(obstacles) if n_obs else (), procedural=None)
        except ValueError as exc:  # e.g. a start the config's own checks refuse
            reason = str(exc)
            continue
        params = TaskParams(template.split, kind, float(cum[-1]), measured, shape, spacing,
                            jitter, tuple(float(r) for r in radii), attempt)
        return task, params
    raise ValueError(
        f"procedural: no task passed the rejection rules in {spec.max_tries} draws (last: "
        f"{reason}); widen the ranges of procedural.{template.split}, lower "
        "procedural.max_obstacles or raise procedural.max_tries")


def _place_obstacles(
    path: paths.Path, s: np.ndarray, cum: np.ndarray, start: np.ndarray, slots: np.ndarray,
    radii: np.ndarray, template: ScenarioConfig, noise: float, rng: np.random.Generator,
) -> np.ndarray | None:
    """``(n, 3)`` obstacles placed by the rules of the module docstring, or ``None``.

    Args:
        slots: ``(m, 2)`` the formation's points around the leader, as it starts [m].
    """
    out = np.zeros((radii.size, 3))
    total = cum[-1]
    end = path.evaluate(np.array([path.length]), order=0)[0][0]
    reach = template.robot_radius + noise + template.obstacle_activation
    radius_f = float(np.linalg.norm(slots, axis=1).max())
    # the robots' reference tracks: the path shifted by each slot, the formation turned by
    # up to TRACK_TURN either way (its final orientation depends on the start noise)
    p = path.evaluate(s[::8], order=0)[0]
    tracks = np.concatenate([
        (p[:, None, :] + slots @ np.array([[math.cos(a), math.sin(a)],
                                           [-math.sin(a), math.cos(a)]])[None]).reshape(-1, 2)
        for a in np.linspace(-TRACK_TURN, TRACK_TURN, 5)])
    for j, r in enumerate(radii):
        width = radius_f + r + template.obstacle_activation
        for _ in range(OBSTACLE_TRIES):
            at = float(np.interp(rng.uniform(0.0, max(total - 1.0, 0.0)), cum, s))
            q, dq = (a[0] for a in path.evaluate(np.array([at]), order=1)[:2])
            normal = np.array([-dq[1], dq[0]]) / math.hypot(dq[0], dq[1])
            c = q + float(rng.uniform(-width, width)) * normal
            if np.linalg.norm(start - c, axis=1).min() - r < reach:
                continue
            if np.linalg.norm(end - c) - r < radius_f + template.robot_radius + 0.3:
                continue
            if np.linalg.norm(tracks - c, axis=1).min() - r < template.robot_radius + TRACK_MARGIN:
                continue
            if j and (np.linalg.norm(out[:j, :2] - c, axis=1) - out[:j, 2] - r).min() < OBSTACLE_GAP:
                continue
            out[j] = (c[0], c[1], r)
            break
        else:
            return None
    return out


# ----------------------------------------------------------------------------------------------
# The scenario
# ----------------------------------------------------------------------------------------------

DESCRIPTION = (
    "A new task at every reset: a random path (straight, sine, arc, lemniscate or waypoints), "
    "a random rigid formation of m robots (4 by default), 0-3 obstacles near the path and "
    "random start poses, drawn from the env's generator; the test split draws formation "
    "sizes, path curvatures and obstacle radii the train split never does "
    "(formation_envs.procedural)."
)


def template_config(spec: ProceduralSpec, split: str = "train") -> ScenarioConfig:
    """The ``procedural`` config of ``spec`` and ``split``.

    Its shared fields (gains, ``dt``, limits, rewards, noise, ``max_cycles``, ...) apply to
    every drawn task; its formation, path, start poses and obstacles are a placeholder
    (the nominal shape on a straight path), replaced at every reset.
    """
    val.choice("split", split, list(SPLITS))
    pts = fm.shape_points(spec.shapes[0], spec.m, float(np.mean(spec.train.spacing)))
    poses = np.column_stack([1.2 * pts, np.zeros(spec.m)])
    config = ScenarioConfig(
        name="procedural",
        description=DESCRIPTION,
        formation=fm.rigid_with_stiffness(pts),
        path=paths.StraightPath(length=float(np.mean(spec.path_length))),
        initial_poses=val.as_tuple(poses),
        dt=0.05,
        max_cycles=1200,
        init_position_noise=0.05,
        init_heading_noise=0.1,
        procedural=spec,
        observation=ObservationConfig(n_obstacles=spec.max_obstacles,
                                      max_obstacle_radius=spec.radius_bound),
    )
    if split == "test":
        config = with_overrides(dataclasses.replace(config, split="test"), **TEST_CONDITIONS)
    return config


def procedural_config(split: str = "train", **overrides: Any) -> ScenarioConfig:
    """``scenarios.get("procedural", split=..., **overrides)``.

    ``procedural`` may be a :class:`ProceduralSpec` or a dict of its fields (nested
    dicts for ``train`` / ``test``); the other overrides apply to the shared fields.

    Raises:
        ValueError: an unknown key or bad value, or an override of a drawn field
            (:data:`DRAWN_FIELDS`).
    """
    for key in DRAWN_FIELDS:
        if key in overrides:
            raise ValueError(f"{key}: the procedural scenario draws it at every reset; change "
                             "the generator through procedural={...} (see "
                             "formation_envs.procedural.ProceduralSpec)")
    spec: Any = ProceduralSpec()
    if "procedural" in overrides:
        value = overrides.pop("procedural")
        if isinstance(value, ProceduralSpec):
            spec = value
        elif isinstance(value, Mapping):
            spec = _replace(spec, value, "procedural")
        else:
            raise ValueError(f"procedural: expected a ProceduralSpec or a dict of its fields, "
                             f"got {value!r:.80}")
    config = template_config(spec, split)
    return with_overrides(config, **overrides) if overrides else config


# ----------------------------------------------------------------------------------------------
# What the simulator checks
# ----------------------------------------------------------------------------------------------


def check_template(config: ScenarioConfig) -> None:
    """Refuse a procedural config whose drawn tasks could not share one batch: the
    observation layout (slot counts, bounds) must be the same for every draw.

    Raises:
        ValueError: ``procedural.m`` differs from the config's ``m``, no fixed number of
            obstacle slots, or an obstacle-radius bound below the largest drawn radius.
    """
    spec = config.procedural
    if not isinstance(spec, ProceduralSpec):
        raise ValueError("config: expected a procedural ScenarioConfig "
                         "(formation_envs.scenarios.get('procedural'))")
    if spec.m != config.m:
        raise ValueError(f"procedural.m: {spec.m} differs from the config's m = {config.m}; "
                         "build it with formation_envs.scenarios.get('procedural', "
                         f"procedural={{'m': {spec.m}}})")
    oc = config.observation
    if oc.n_obstacles is None:
        raise ValueError("observation.n_obstacles: the procedural scenario needs a fixed "
                         f"number of obstacle slots (an integer; default {spec.max_obstacles})")
    if oc.max_obstacle_radius is None or oc.max_obstacle_radius < spec.radius_bound:
        raise ValueError(f"observation.max_obstacle_radius: must be >= the largest drawn "
                         f"radius {spec.radius_bound:g} m, got {oc.max_obstacle_radius}")


__all__ = [
    "DRAWN_FIELDS",
    "PATH_KINDS",
    "RANGE_LIMITS",
    "SHAPE_KINDS",
    "ProceduralSpec",
    "SplitRanges",
    "TaskParams",
    "check_template",
    "draw_task",
    "max_curvature",
    "path_geometry",
    "procedural_config",
    "template_config",
]
