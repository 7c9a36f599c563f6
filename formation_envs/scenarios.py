r"""Named scenarios: the paper's figures and more.

>>> from formation_envs import scenarios
>>> scenarios.names()[:2]
['triangle', 'triangle_obstacle']
>>> cfg = scenarios.get("triangle", gains={"gamma": 5.0, "k": 2.0}, dt=0.01)

Every scenario is a function returning a validated
:class:`~formation_envs.config.ScenarioConfig`; :func:`get` applies keyword
overrides named after the config's fields (nested groups as dicts) and refuses
unknown keys and unknown names with :class:`ValueError`.

**Splits.** ``get(name)`` is the ``"train"`` split: the scenario's nominal
distribution. ``get(name, split="test")`` gives its held-out test conditions, the
same for every scenario except for the path (defined beside each scenario, see
:func:`test_conditions`):

* headings drawn anywhere in :math:`[-\pi, \pi)` (``init_heading_noise = π``) and
  start positions spread ±0.25 m per axis (train: ±0.05 m, ±0.1 rad);
* the path's parameters perturbed (amplitude, wavelength, radius, heading, waypoints);
* modest noise: positions σ = 0.01 m, headings 0.02 rad, speed 0.02 m/s, turn rate
  0.05 rad/s;
* a small constant cross-drift ``disturbance = (0, 0.02)`` m/s (7 % of the leader's
  top speed on most scenarios).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from . import formations as fm
from . import paths, presets
from .config import SPLITS, TEST_CONDITIONS, Gains, ScenarioConfig, with_overrides
from .validation import as_tuple, choice


@dataclass(frozen=True)
class _Entry:
    """A registered scenario: its train config (``build(max_cycles=...)``), its test split's
    own overrides and its episode length (known without building the config: what the
    Gymnasium registration reads at import), or a ``custom`` getter
    ``(split, **overrides) -> ScenarioConfig`` that handles both splits."""

    build: Callable[..., ScenarioConfig] | None
    test: Mapping[str, Any]
    max_cycles: int
    custom: Callable[..., ScenarioConfig] | None = None


_REGISTRY: dict[str, _Entry] = {}


def _scenario(test: Mapping[str, Any], max_cycles: int
              ) -> Callable[[Callable[..., ScenarioConfig]], Callable[..., ScenarioConfig]]:
    """Register a scenario function ``(max_cycles) -> ScenarioConfig`` with the path
    perturbation of its test split and its episode length [steps]."""

    def register(func: Callable[..., ScenarioConfig]) -> Callable[..., ScenarioConfig]:
        _REGISTRY[func.__name__] = _Entry(func, MappingProxyType(dict(test)), max_cycles)
        return func

    return register


def register_custom(name: str, getter: Callable[..., ScenarioConfig], max_cycles: int) -> None:
    """Register a scenario built by ``getter(split=..., **overrides)`` (e.g. ``procedural``)
    whose configs have ``max_cycles`` by default."""
    _REGISTRY[name] = _Entry(None, MappingProxyType({}), max_cycles, getter)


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


@_scenario(test={"path": {"amplitude": 0.8, "wavelength": 5.0}}, max_cycles=600)
def triangle(max_cycles: int) -> ScenarioConfig:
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
        max_cycles=max_cycles,
        init_position_noise=0.05,
        init_heading_noise=0.1,
    )


@_scenario(test={"path": {"heading": 0.1}}, max_cycles=600)
def triangle_obstacle(max_cycles: int) -> ScenarioConfig:
    path = paths.StraightPath(length=4.0, start=(-1.0, 0.0), heading=0.0)
    tri = fm.regular_polygon(3, 1.0)  # one vertex ahead, on the path
    return ScenarioConfig(
        name="triangle_obstacle",
        description=(
            "The paper's Fig. 2: the triangle of Example IV.1 meets a circular obstacle on "
            "its straight path. The leader (and the front robot's reference) pass straight "
            "through it; the front robot detours over the top of it while the two rear "
            "robots pass beside it, one on each side, and the triangle re-forms behind it."
        ),
        formation=fm.example_iv1(),
        path=path,
        initial_poses=as_tuple(np.column_stack([tri + np.array([-1.0, 0.0]), np.zeros(3)])),
        obstacles=((1.0, 0.0, 0.2),),
        gains=Gains(gamma=5.0, k=2.0, c=1.0, alpha=1.0, c0=0.3, alpha0=1.0, eps=0.05),
        dt=0.05,
        max_cycles=max_cycles,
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


@_scenario(test={"path": {"amplitude": 1.25, "wavelength": 7.0}}, max_cycles=1200)
def line_sine(max_cycles: int) -> ScenarioConfig:
    return _shape_scenario(
        "line_sine",
        "Four robots line abreast (0.8 m apart, rigid form) along a sinusoid.",
        fm.line(4, 0.8),
        paths.SinePath(amplitude=1.0, wavelength=8.0, length=8.0),
        start={"spread": 1.3, "rotation": 0.4, "seed": 3},
        max_cycles=max_cycles,
    )


@_scenario(test={"path": {"waypoints": ((0, 0), (2.5, 0.6), (5, 0.2), (7.5, -0.8), (10, 0))}},
           max_cycles=1500)
def wedge_waypoints(max_cycles: int) -> ScenarioConfig:
    return _shape_scenario(
        "wedge_waypoints",
        "Five robots in a V (wedge, 0.7 m spacing) on a smooth path through waypoints, "
        "passing two obstacles beside the path.",
        fm.wedge(5, 0.7),
        paths.WaypointPath(waypoints=((0, 0), (2.5, 0.8), (5, 0), (7.5, -1.0), (10, 0))),
        start={"spread": 1.2, "rotation": -0.3, "seed": 5},
        obstacles=((4.0, 1.3, 0.25), (7.0, -2.1, 0.3)),
        max_cycles=max_cycles,
    )


@_scenario(test={"path": {"radius": 2.6}}, max_cycles=1500)
def octagon_circle(max_cycles: int) -> ScenarioConfig:
    return _shape_scenario(
        "octagon_circle",
        "Eight robots on a regular octagon (side 0.6 m) circling for three quarters of a lap.",
        fm.regular_polygon(8, 0.6),
        paths.CirclePath(radius=3.0, laps=0.75),
        start={"spread": 1.25, "rotation": 0.2, "seed": 8},
        max_cycles=max_cycles,
    )


@_scenario(test={"path": {"size": 2.6}}, max_cycles=2000)
def square_figure_eight(max_cycles: int) -> ScenarioConfig:
    pts = fm.square(0.8)
    return _shape_scenario(
        "square_figure_eight",
        "Four robots holding a square (side 0.8 m) by absolute offsets (orientation fixed "
        "in the non-rotating leader frame) around a figure-eight.",
        pts,
        paths.LemniscatePath(size=3.0),
        start={"spread": 1.4, "rotation": 0.3, "seed": 4},
        formation=fm.OffsetFormation(offsets=as_tuple(pts)),
        max_cycles=max_cycles,
    )


@_scenario(test={"path": {"heading": 0.05}}, max_cycles=2000)
def column_obstacles(max_cycles: int) -> ScenarioConfig:
    return _shape_scenario(
        "column_obstacles",
        "Four robots in a column (0.7 m apart) on a straight path, weaving past three "
        "obstacles placed on and beside the path.",
        fm.column(4, 0.7),
        paths.StraightPath(length=10.0),
        start={"spread": 1.1, "rotation": 0.0, "seed": 6},
        obstacles=((2.5, 0.35, 0.2), (4.5, -0.3, 0.2), (6.5, 0.0, 0.2)),
        max_cycles=max_cycles,
    )


@_scenario(test={"path": {"amplitude": 1.0, "wavelength": 9.0}}, max_cycles=1500)
def grid_nine(max_cycles: int) -> ScenarioConfig:
    return _shape_scenario(
        "grid_nine",
        "Nine robots in a 3 x 3 grid (0.7 m spacing) along a gentle sinusoid.",
        fm.grid(3, 3, 0.7),
        paths.SinePath(amplitude=0.8, wavelength=10.0, length=8.0),
        start={"spread": 1.2, "rotation": 0.15, "seed": 9},
        max_cycles=max_cycles,
    )


def names() -> list[str]:
    """Every scenario name, the paper's two figures first."""
    return list(_REGISTRY)


def camel_case(name: str) -> str:
    """``"triangle_obstacle" -> "TriangleObstacle"`` (used in Gymnasium IDs)."""
    return "".join(part.capitalize() for part in name.split("_"))


def _entry(name: str) -> _Entry:
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"scenario: unknown name {name!r}; available: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def test_conditions(name: str) -> dict[str, Any]:
    """The overrides that turn scenario ``name``'s train split into its test split."""
    entry = _entry(name)
    if entry.custom is not None:
        raise ValueError(f"scenario {name!r}: its test split is drawn by its generator "
                         "(see formation_envs.procedural)")
    return {**TEST_CONDITIONS, **entry.test}


def get(name: str, /, *, split: str = "train", preset: str | None = None,
        **overrides: Any) -> ScenarioConfig:
    """The validated config of scenario ``name`` and ``split``, with keyword overrides applied.

    Args:
        name: A name from :func:`names`.
        split: ``"train"`` (nominal) or ``"test"`` (held-out conditions, see the module
            docstring); user overrides apply on top of either.
        preset: ``None``, or a platform preset that refits the split's task
            (``"robotarium"``: :mod:`formation_envs.presets`); user overrides apply on top,
            in the preset's units (``procedural``'s generator spec, ``procedural={...}``,
            is refitted with the scenario).
        **overrides: Config fields (nested groups as dicts).

    Raises:
        ValueError: unknown scenario, split or preset, unknown override key or invalid
            value.
    """
    entry = _entry(name)
    choice("split", split, list(SPLITS))
    if entry.custom is not None:
        if preset is None:
            return entry.custom(split=split, **overrides)
        # the generator's spec (procedural=...) is part of the scenario the preset refits;
        # the other overrides apply on top, in the preset's units; the getter sees them
        # first for its own refusals (a drawn field such as formation= is refused there)
        spec = {"procedural": overrides.pop("procedural")} if "procedural" in overrides else {}
        entry.custom(split=split, **spec, **overrides)
        config = presets.apply(entry.custom(split=split, **spec), preset)
        return with_overrides(config, **overrides) if overrides else config
    assert entry.build is not None
    config = entry.build(max_cycles=entry.max_cycles)
    if split != config.split:
        config = with_overrides(replace(config, split=split), **test_conditions(name))
    config = presets.apply(config, preset)
    return with_overrides(config, **overrides) if overrides else config


def max_cycles(name: str) -> int:
    """Scenario ``name``'s episode length [steps] (``get(name).max_cycles``, without building
    the config)."""
    return _entry(name).max_cycles


def describe(name: str) -> str:
    """The scenario's one-paragraph description."""
    return get(name).description


from .procedural import MAX_CYCLES, procedural_config  # noqa: E402  (last: the last name)

register_custom("procedural", procedural_config, MAX_CYCLES)
