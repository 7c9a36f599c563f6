"""Named scenarios: the paper's figures and more.

>>> from formation_envs import scenarios
>>> scenarios.names()[:2]
['triangle', 'triangle_obstacle']
>>> cfg = scenarios.get("triangle", gains={"gamma": 5.0, "k": 2.0}, dt=0.01)

Every scenario is a function returning a validated
:class:`~formation_envs.config.ScenarioConfig`; :func:`get` applies keyword
overrides named after the config's fields (nested groups as dicts) and refuses
unknown keys and unknown names with :class:`ValueError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from . import formations as fm
from . import paths
from .config import Gains, ScenarioConfig, with_overrides
from .validation import as_tuple

_REGISTRY: dict[str, Callable[[], ScenarioConfig]] = {}


def _scenario(func: Callable[[], ScenarioConfig]) -> Callable[[], ScenarioConfig]:
    _REGISTRY[func.__name__] = func
    return func


def _start_poses(
    points: np.ndarray, path: paths.Path, *, spread: float, rotation: float, seed: int
) -> tuple:
    """Deterministic off-formation start: the shape scaled by ``spread``,
    rotated by ``rotation`` [rad] and jittered (fixed ``seed``) around the path's
    start, headings along the path's initial tangent plus jitter."""
    rng = np.random.default_rng(seed)
    p0, dp0 = path.evaluate(np.zeros(1), order=1)[:2]
    heading = math.atan2(dp0[0, 1], dp0[0, 0])
    c, s = math.cos(rotation), math.sin(rotation)
    rot = np.array([[c, -s], [s, c]])
    xy = spread * points @ rot.T + p0[0] + rng.uniform(-0.1, 0.1, size=points.shape)
    phi = heading + rng.uniform(-0.4, 0.4, size=len(points))
    return as_tuple(np.column_stack([xy, phi]))


@_scenario
def triangle() -> ScenarioConfig:
    path = paths.SinePath(amplitude=0.6, wavelength=6.0, length=4.0)
    return ScenarioConfig(
        name="triangle",
        description=(
            "The paper's Fig. 1: Example IV.1 (equilateral triangle of side 1 m centred on "
            "the leader) following a curved path; the robots start off-formation and the "
            "references descend F until the triangle forms around the leader."
        ),
        formation=fm.example_iv1(),
        path=path,
        initial_poses=((-0.3, 0.9, 0.3), (0.5, -0.6, 1.6), (-1.0, -0.5, -0.6)),
        gains=Gains(gamma=5.0, k=2.0, c=1.0, alpha=1.0, c0=0.3, alpha0=1.0, eps=0.05),
        dt=0.05,
        max_cycles=600,
        init_position_noise=0.05,
        init_heading_noise=0.1,
    )


@_scenario
def triangle_obstacle() -> ScenarioConfig:
    path = paths.StraightPath(length=4.0, start=(-1.0, 0.0), heading=0.0)
    tri = fm.regular_polygon(3, 1.0)  # one vertex ahead, on the path
    return ScenarioConfig(
        name="triangle_obstacle",
        description=(
            "The paper's Fig. 2: the triangle of Example IV.1 meets a circular obstacle on "
            "its straight path. The leader (and the front robot's reference) pass straight "
            "through it; the robots go around it on different sides and the triangle "
            "re-forms behind it."
        ),
        formation=fm.example_iv1(),
        path=path,
        initial_poses=as_tuple(np.column_stack([tri + np.array([-1.0, 0.0]), np.zeros(3)])),
        obstacles=((1.0, 0.0, 0.2),),
        gains=Gains(gamma=5.0, k=2.0, c=1.0, alpha=1.0, c0=0.3, alpha0=1.0, eps=0.05),
        dt=0.05,
        max_cycles=600,
        init_position_noise=0.05,
        init_heading_noise=0.1,
    )


def _shape_scenario(
    name: str,
    description: str,
    points: np.ndarray,
    path: paths.Path,
    start: dict[str, Any],
    formation: fm.Formation | None = None,
    **fields: Any,
) -> ScenarioConfig:
    """A scenario with the shared defaults: the rigid form of ``points`` (stiffness
    scaled for dt = 0.05 s), an off-formation start from :func:`_start_poses`, and
    small start noise."""
    fields = {"dt": 0.05, "init_position_noise": 0.05, "init_heading_noise": 0.1, **fields}
    return ScenarioConfig(
        name=name,
        description=description,
        formation=fm.rigid_with_stiffness(points) if formation is None else formation,
        path=path,
        initial_poses=_start_poses(points, path, **start),
        **fields,
    )


@_scenario
def line_sine() -> ScenarioConfig:
    return _shape_scenario(
        "line_sine",
        "Four robots line abreast (0.8 m apart, rigid form) along a sinusoid.",
        fm.line(4, 0.8),
        paths.SinePath(amplitude=1.0, wavelength=8.0, length=8.0),
        start={"spread": 1.3, "rotation": 0.4, "seed": 3},
        max_cycles=1200,
    )


@_scenario
def wedge_waypoints() -> ScenarioConfig:
    return _shape_scenario(
        "wedge_waypoints",
        "Five robots in a V (wedge, 0.7 m spacing) on a smooth path through waypoints, "
        "passing two obstacles beside the path.",
        fm.wedge(5, 0.7),
        paths.WaypointPath(waypoints=((0, 0), (2.5, 0.8), (5, 0), (7.5, -1.0), (10, 0))),
        start={"spread": 1.2, "rotation": -0.3, "seed": 5},
        obstacles=((4.0, 1.3, 0.25), (7.0, -2.1, 0.3)),
        max_cycles=1500,
    )


@_scenario
def octagon_circle() -> ScenarioConfig:
    return _shape_scenario(
        "octagon_circle",
        "Eight robots on a regular octagon (side 0.6 m) circling for three quarters of a lap.",
        fm.regular_polygon(8, 0.6),
        paths.CirclePath(radius=3.0, laps=0.75),
        start={"spread": 1.25, "rotation": 0.2, "seed": 8},
        max_cycles=1500,
    )


@_scenario
def square_figure_eight() -> ScenarioConfig:
    pts = fm.square(0.8)
    return _shape_scenario(
        "square_figure_eight",
        "Four robots holding a square (side 0.8 m) by absolute offsets (orientation fixed "
        "in the non-rotating leader frame) around a figure-eight.",
        pts,
        paths.LemniscatePath(size=3.0),
        start={"spread": 1.4, "rotation": 0.3, "seed": 4},
        formation=fm.OffsetFormation(offsets=as_tuple(pts)),
        max_cycles=2000,
    )


@_scenario
def column_obstacles() -> ScenarioConfig:
    return _shape_scenario(
        "column_obstacles",
        "Four robots in a column (0.7 m apart) on a straight path, weaving past three "
        "obstacles placed on and beside the path.",
        fm.column(4, 0.7),
        paths.StraightPath(length=10.0),
        start={"spread": 1.1, "rotation": 0.0, "seed": 6},
        obstacles=((2.5, 0.35, 0.2), (4.5, -0.3, 0.2), (6.5, 0.0, 0.2)),
        max_cycles=2000,
    )


@_scenario
def grid_nine() -> ScenarioConfig:
    return _shape_scenario(
        "grid_nine",
        "Nine robots in a 3 x 3 grid (0.7 m spacing) along a gentle sinusoid.",
        fm.grid(3, 3, 0.7),
        paths.SinePath(amplitude=0.8, wavelength=10.0, length=8.0),
        start={"spread": 1.2, "rotation": 0.15, "seed": 9},
        max_cycles=1500,
    )


def names() -> list[str]:
    """Every scenario name, the paper's two figures first."""
    return list(_REGISTRY)


def camel_case(name: str) -> str:
    """``"triangle_obstacle" -> "TriangleObstacle"`` (used in Gymnasium IDs)."""
    return "".join(part.capitalize() for part in name.split("_"))


def get(name: str, /, **overrides: Any) -> ScenarioConfig:
    """The validated config of scenario ``name`` with keyword overrides applied.

    Raises:
        ValueError: unknown scenario, unknown override key or invalid value.
    """
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"scenario: unknown name {name!r}; available: {', '.join(_REGISTRY)}")
    config = _REGISTRY[name]()
    return with_overrides(config, **overrides) if overrides else config


def describe(name: str) -> str:
    """The scenario's one-paragraph description."""
    return get(name).description
