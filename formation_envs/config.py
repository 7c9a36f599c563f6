"""Validated, frozen configuration of a formation scenario.

A :class:`ScenarioConfig` is everything the simulator needs: the formation
function, the leader path, the paper's gains, the time step, control limits,
obstacles, starting poses, reward weights and the observation layout. Every
field is checked when the config is built; a bad value raises
:class:`ValueError` naming the dotted field and its allowed range.

:func:`with_overrides` applies keyword overrides named after the fields
(nested groups as dicts), refusing unknown keys. It is what
``formation_envs.scenarios.get(name, **overrides)`` and every environment
constructor use.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from . import validation as val
from .formations import Formation, shape_points
from .paths import Path
from .safety import MAX_DISTURBANCE, MAX_MAGNITUDE


@dataclass(frozen=True)
class Gains:
    r"""The paper's gains (Sections II, III), all > 0.

    Attributes:
        gamma: :math:`\gamma`, speed gain of Algorithm III.1, :math:`v=\gamma\rho\cos\Delta\varphi` [1/s].
        k: :math:`k`, heading gain, :math:`\omega = k\Delta\varphi + \dot\varphi_a` [1/s].
        c: :math:`c`, reference speed scale,
            :math:`\dot{\tilde x}_{id} = -c\,e^{-\alpha\rho_i}\nabla_i F` [m/s per unit of ∇F].
        alpha: :math:`\alpha_i` (same for every robot), how much a reference waits for its robot [1/m].
        c0: :math:`c_0`, the leader's top speed along its path [m/s].
        alpha0: :math:`\alpha_0`, how much the leader waits for the formation [1/m].
        eps: :math:`\varepsilon`, radius of the ball in which the bearing rate is blended
            with the reference's heading rate [m].
    """

    gamma: float = 5.0
    k: float = 2.0
    c: float = 1.0
    alpha: float = 1.0
    c0: float = 0.3
    alpha0: float = 1.0
    eps: float = 0.05

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, val.positive(f"gains.{f.name}", getattr(self, f.name)))


@dataclass(frozen=True)
class RewardWeights:
    r"""Weights (>= 0) and scales of the named per-robot reward terms.

    The reward of robot :math:`i` after a step is the sum of the terms below. Every
    term is bounded, so the total lies in :meth:`bounds` for every state and action
    (with the default weights in [-26.6, 1]). Tracking and formation
    errors enter through the saturating map :math:`x / (1 + x)`, which keeps small
    errors apart (:math:`\rho = 0.01` m costs 0.09, :math:`\rho = 0.05` m costs 0.33
    with the default scale) and still grows with large ones without exceeding 1.

    ======================  ===================================================  =======  ======
    term                    value                                                range    weight
    ======================  ===================================================  =======  ======
    ``tracking``            :math:`-w\,[(1-\beta)\,S(\rho_i/\rho_s)`            [-w, 0]  1
                            :math:`+\,\beta\,S(\rho_i/\rho_f)]`, :math:`S(x) =
                            x/(1+x)`; :math:`\rho_s` = ``tracking_scale``,
                            :math:`\rho_f` = ``tracking_far_scale``,
                            :math:`\beta` = ``tracking_far_share`` (0: one
                            scale, the v1 reward)
    ``formation``           :math:`-w\,e/(1+e)`, :math:`e=\sqrt{F(x-x_0)/F_s}`,  [-w, 0]  1
                            :math:`F_s` = F of the shape grown by
                            ``formation_scale`` (dimensionless; shared)
    ``progress``            :math:`+w\,\Delta\ell_0/(c_0\,dt)`, the leader's     [0, w]   1
                            distance along its path this step (1 at full
                            speed; shared)
    ``control``             :math:`-w\,(\hat v^2+\hat\omega^2)/2`, commanded     [-w, 0]  0.1
                            controls over the limits (clipped to 1)
    ``smoothness``          :math:`-w\,\lVert\hat u_t-\hat u_{t-1}\rVert^2/8`,   [-w, 0]  0.5
                            change of the normalised controls (bang-bang: -w)
    ``obstacle_margin``     :math:`-w\,\min(1,\max(0, 1 - c_i/d_s))`, clearance  [-w, 0]  2
                            :math:`c_i` to the nearest obstacle's surface
                            below ``safety_distance`` :math:`d_s`
    ``robot_margin``        the same for the gap between robot bodies            [-w, 0]  2
    ``obstacle_collision``  :math:`-w` while robot :math:`i` overlaps an         {-w, 0}  10
                            obstacle
    ``robot_collision``     :math:`-w` while it overlaps another robot           {-w, 0}  10
    ``intervention``        :math:`-w\,\min(1, \lVert\hat u_{cmd} - \hat u\rVert      [-w, 0]  0
                            /2\sqrt 2)`, how far the safety filter moved the
                            normalised commanded controls (0 without a filter)
    ======================  ===================================================  =======  ======

    Attributes:
        tracking_scale: :math:`\rho_s`, the tracking error that costs half the
            tracking weight [m].
        tracking_far_scale: :math:`\rho_f`, the second, coarser tracking scale [m]: the
            error at which the far part costs half its share. With
            :math:`\rho_s = 0.1` m alone the term is nearly flat beyond 0.5 m; a share
            :math:`\beta` at :math:`\rho_f = 1` m keeps a slope out to a few metres while
            :math:`1-\beta` of the weight keeps the precision near 0.
        tracking_far_share: :math:`\beta \in [0, 1]`, the share of the tracking weight on
            the far scale (default 0: the single-scale term).
        formation_scale: :math:`s`, relative growth of the shape that counts as
            formation error 1 (0.1: the shape 10 % too large) [1].
        safety_distance: :math:`d_s`, the margin below which approaching an obstacle
            or another robot is penalised [m] (the expert keeps about 0.16 m from the
            obstacle on ``triangle_obstacle``).
    """

    tracking: float = 1.0
    formation: float = 1.0
    progress: float = 1.0
    control: float = 0.1
    smoothness: float = 0.5
    obstacle_margin: float = 2.0
    robot_margin: float = 2.0
    obstacle_collision: float = 10.0
    robot_collision: float = 10.0
    intervention: float = 0.0
    tracking_scale: float = 0.1
    formation_scale: float = 0.1
    safety_distance: float = 0.1
    tracking_far_scale: float = 1.0
    tracking_far_share: float = 0.0

    #: The scale parameters (> 0) [m or 1].
    SCALES: ClassVar[tuple[str, ...]] = ("tracking_scale", "formation_scale", "safety_distance",
                                         "tracking_far_scale")
    #: The shares (in [0, 1]) that split a term's weight.
    SHARES: ClassVar[tuple[str, ...]] = ("tracking_far_share",)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            name = f"rewards.{f.name}"
            value = getattr(self, f.name)
            if f.name in self.SCALES:
                value = val.positive(name, value)
            elif f.name in self.SHARES:
                value = val.real(name, value, low=0.0, high=1.0)
            else:
                value = val.nonnegative(name, value)
            object.__setattr__(self, f.name, value)

    @property
    def weights(self) -> dict[str, float]:
        """Weight of every term, by term name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in self.SCALES + self.SHARES}

    def bounds(self) -> tuple[float, float]:
        """``(low, high)`` of one robot's reward per step, for every state and action."""
        w = self.weights
        return -sum(v for k, v in w.items() if k != "progress"), w["progress"]


@dataclass(frozen=True)
class NoiseConfig:
    r"""Measurement and actuation noise (zero-mean Gaussian, standard deviations, all >= 0).

    Drawn every step (and at reset) from each env's own generator, so the same seed
    gives the same noise in every view. Measurement noise perturbs what each robot
    observes, not the simulated state: robot :math:`j`'s position is measured as
    :math:`x_j + n_j` and robot :math:`i`'s heading as :math:`\varphi_i + \eta_i`, and
    every relative vector of robot :math:`i`'s observation is formed from measured
    positions and rotated by its measured heading. Actuation noise is added to the
    commanded ``v`` and ``omega`` before they are applied (after saturation).

    Attributes:
        position: σ of each measured position component [m].
        heading: σ of each measured heading [rad].
        speed: σ added to the applied speed [m/s].
        turn_rate: σ added to the applied turn rate [rad/s].
    """

    position: float = 0.0
    heading: float = 0.0
    speed: float = 0.0
    turn_rate: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, val.real(f"noise.{f.name}", getattr(self, f.name),
                                                      low=0.0, high=10.0))

    @property
    def measurement(self) -> bool:
        """Whether observations are perturbed."""
        return self.position > 0.0 or self.heading > 0.0

    @property
    def actuation(self) -> bool:
        """Whether applied controls are perturbed."""
        return self.speed > 0.0 or self.turn_rate > 0.0


@dataclass(frozen=True)
class ObservationConfig:
    """What each robot observes (see :mod:`formation_envs.observations` for the layout).

    Attributes:
        n_neighbors: Number of neighbour slots; ``None`` = all other robots (``m - 1``,
            capped at 8). At most ``m - 1`` unless ``neighbor_mask`` pads the empty ones.
        neighbor_mask: Add the ``neighbor_present`` slots (1 for a real neighbour, 0 for
            an empty slot) and allow ``n_neighbors > m - 1``, the empty slots zero: one
            layout for every team size (a policy trained with ``n_neighbors = 8`` runs
            every scenario from 2 to 9 robots).
        n_obstacles: Number of nearest obstacles observed (padded with empty
            slots when fewer exist); ``None`` = all obstacles of the scenario.
        position_clip: Relative positions are clipped to ``±position_clip`` [m].
        velocity_clip: Velocities (and last controls of unlimited robots) to
            ``±velocity_clip`` [m/s or rad/s].
        acceleration_clip: Accelerations to ``±acceleration_clip`` [m/s²].
        max_obstacle_radius: Upper bound of the ``obstacle_radius`` slots [m]; ``None``:
            the largest obstacle of the scenario (a generator of random obstacles sets it).
        dtype: ``"float32"`` (default, what RL libraries expect) or ``"float64"``
            (bit-faithful observations, e.g. to reproduce :func:`simulate` exactly).
    """

    n_neighbors: int | None = None
    neighbor_mask: bool = False
    n_obstacles: int | None = None
    position_clip: float = 20.0
    velocity_clip: float = 20.0
    acceleration_clip: float = 200.0
    max_obstacle_radius: float | None = None
    dtype: str = "float32"

    def __post_init__(self) -> None:
        if self.n_neighbors is not None:
            val.integer("observation.n_neighbors", self.n_neighbors, low=0, high=64)
        object.__setattr__(self, "neighbor_mask",
                           val.boolean("observation.neighbor_mask", self.neighbor_mask))
        if self.n_obstacles is not None:
            val.integer("observation.n_obstacles", self.n_obstacles, low=0, high=64)
        for name in ("position_clip", "velocity_clip", "acceleration_clip"):
            object.__setattr__(
                self, name, val.positive(f"observation.{name}", getattr(self, name))
            )
        if self.max_obstacle_radius is not None:
            object.__setattr__(self, "max_obstacle_radius", val.nonnegative(
                "observation.max_obstacle_radius", self.max_obstacle_radius))
        val.choice("observation.dtype", self.dtype, ["float32", "float64"])


#: The scenario splits: nominal training conditions and held-out test conditions.
SPLITS: tuple[str, ...] = ("train", "test")
#: How the env views read an action (``ScenarioConfig.action_mode``).
ACTION_MODES: tuple[str, ...] = ("direct", "residual", "increment", "lowpass")

#: Held-out conditions shared by every scenario's ``"test"`` split
#: (:mod:`formation_envs.scenarios`): headings anywhere, a wider start spread, measurement
#: and actuation noise and a constant cross-drift.
TEST_CONDITIONS: Mapping[str, Any] = MappingProxyType({
    "init_position_noise": 0.25,
    "init_heading_noise": math.pi,
    "noise": {"position": 0.01, "heading": 0.02, "speed": 0.02, "turn_rate": 0.05},
    "disturbance": (0.0, 0.02),
})

# -- the procedural generator's spec (what formation_envs.procedural draws) ---------------

#: Path kinds the generator draws from.
PATH_KINDS: tuple[str, ...] = ("straight", "sine", "arc", "lemniscate", "waypoints")
#: Shape kinds (keys of :data:`formation_envs.formations.SHAPES` valid for every m).
SHAPE_KINDS: tuple[str, ...] = ("polygon", "line", "column", "wedge", "grid")

Band = tuple[float, float]


@dataclass(frozen=True)
class SplitRanges:
    """The ranges one split draws from (``(low, high)`` each, inclusive).

    Attributes:
        spacing: Nearest-neighbour spacing of the formation shape [m].
        curvature: Largest curvature of the leader's path [1/m].
        obstacle_radius: Obstacle radii [m].
    """

    spacing: Band
    curvature: Band
    obstacle_radius: Band


#: Allowed bounds of each :class:`SplitRanges` field.
RANGE_LIMITS: dict[str, tuple[float, float]] = {
    "spacing": (0.2, 5.0),
    "curvature": (0.0, 2.0),
    "obstacle_radius": (0.01, 1.0),
}


def _band(name: str, value: Any, low: float, high: float) -> Band:
    """A validated ``(lo, hi)`` range with ``low <= lo <= hi <= high``."""
    arr = val.array(name, value, (2,))
    lo, hi = float(arr[0]), float(arr[1])
    if not (low <= lo <= hi <= high):
        raise ValueError(f"{name}: expected (low, high) with {low:g} <= low <= high <= {high:g}, "
                         f"got ({lo:g}, {hi:g})")
    return lo, hi


def _kinds(name: str, value: Any, options: Sequence[str]) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence) or len(value) == 0:
        raise ValueError(f"{name}: expected a non-empty list of names from {list(options)}, "
                         f"got {value!r:.80}")
    out = tuple(val.choice(name, v, options) for v in value)
    if len(set(out)) != len(out):
        raise ValueError(f"{name}: names must not repeat, got {list(out)}")
    return out


@dataclass(frozen=True)
class ProceduralSpec:
    """What the ``procedural`` scenario draws (validated, frozen).

    Override it field by field through the scenario:
    ``scenarios.get("procedural", procedural={"m": 6, "train": {"spacing": (0.6, 0.8)}})``.

    Attributes:
        m: Number of robots, >= 2.
        max_obstacles: Most obstacles in a task, in [0, 3] (also the number of obstacle
            slots of every observation).
        path_kinds: Path kinds drawn (:data:`PATH_KINDS`).
        shapes: Formation shapes drawn (:data:`SHAPE_KINDS`).
        path_length: Range of the path's length along the curve [m], in [1, 50].
        jitter: Largest per-axis displacement of a shape point, relative to the
            spacing, in [0, 0.1].
        train: Ranges of the train split (:class:`SplitRanges`).
        test: Ranges of the test split; every range disjoint from the train split's.
        max_tries: Draws per reset before the generator gives up, in [1, 10000].
        unit: The generator's own length unit [m], in [0.05, 1]: its fixed lengths (a
            sine's wavelength of 3-6 units, the ±0.1-unit start jitter, the obstacles'
            distances from the path's end and from each other, the tracks' margin, the
            start gap's 0.1) are multiples of it. 1 draws the paper-scale tasks; the
            ``robotarium`` preset draws with 0.6 (:mod:`formation_envs.presets`).
        arena_margin: Where the config has an ``arena``: every drawn task (the path with
            the formation's disc around it, the starts after the worst start noise, the
            obstacles) must fit inside the arena with this much to spare [m], in [0, 1];
            it is then centred in the arena (a draw that does not fit is rejected).
        blocking_obstacles: Share of the drawn obstacles placed *across* a robot's reference
            track instead of off every track, in [0, 1] (0 by default: the references never
            lead a robot into an obstacle). With it the robot on that track must leave its
            reference to get round the obstacle, as in the fixed scenarios with obstacles;
            Algorithm III.1's reactive term does not always manage (see
            :mod:`formation_envs.procedural`), so it is a training distribution, not a
            held-out benchmark.
    """

    m: int = 4
    max_obstacles: int = 3
    path_kinds: tuple[str, ...] = PATH_KINDS
    shapes: tuple[str, ...] = SHAPE_KINDS
    path_length: Band = (4.0, 7.0)
    jitter: float = 0.05
    train: SplitRanges = field(default_factory=lambda: SplitRanges(
        spacing=(0.5, 0.75), curvature=(0.0, 0.45), obstacle_radius=(0.15, 0.3)))
    test: SplitRanges = field(default_factory=lambda: SplitRanges(
        spacing=(1.0, 1.2), curvature=(0.55, 0.9), obstacle_radius=(0.32, 0.42)))
    max_tries: int = 100
    unit: float = 1.0
    arena_margin: float = 0.15
    blocking_obstacles: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "blocking_obstacles", val.real("procedural.blocking_obstacles",
                                                  self.blocking_obstacles, low=0.0, high=1.0))
        set_(self, "m", val.integer("procedural.m", self.m, low=2))
        set_(self, "unit", val.real("procedural.unit", self.unit, low=0.05, high=1.0))
        set_(self, "arena_margin", val.real("procedural.arena_margin", self.arena_margin,
                                            low=0.0, high=1.0))
        set_(self, "max_obstacles", val.integer("procedural.max_obstacles", self.max_obstacles,
                                                low=0, high=3))
        set_(self, "path_kinds", _kinds("procedural.path_kinds", self.path_kinds, PATH_KINDS))
        set_(self, "shapes", _kinds("procedural.shapes", self.shapes, SHAPE_KINDS))
        set_(self, "path_length", _band("procedural.path_length", self.path_length, 1.0, 50.0))
        set_(self, "jitter", val.real("procedural.jitter", self.jitter, low=0.0, high=0.1))
        set_(self, "max_tries", val.integer("procedural.max_tries", self.max_tries, low=1,
                                            high=10000))
        for split in SPLITS:
            ranges = getattr(self, split)
            if not isinstance(ranges, SplitRanges):
                raise ValueError(f"procedural.{split}: expected a SplitRanges or a dict of its "
                                 "fields (spacing, curvature, obstacle_radius)")
            set_(self, split, SplitRanges(**{
                name: _band(f"procedural.{split}.{name}", getattr(ranges, name), *limits)
                for name, limits in RANGE_LIMITS.items()
            }))
        for name in RANGE_LIMITS:
            (a, b), (c, d) = getattr(self.train, name), getattr(self.test, name)
            if not (b < c or d < a):
                raise ValueError(
                    f"procedural.test.{name}: must not overlap procedural.train.{name} = "
                    f"({a:g}, {b:g}) (the test split draws what the train split never does), "
                    f"got ({c:g}, {d:g})")
        for split in SPLITS:
            lo = getattr(self, split).curvature[0]
            if lo > 0 and self.path_kinds == ("straight",):
                raise ValueError(
                    f"procedural.path_kinds: a straight path has curvature 0, outside "
                    f"procedural.{split}.curvature = {getattr(self, split).curvature}; add a "
                    "curved kind")

    def ranges(self, split: str) -> SplitRanges:
        """The ranges of ``split`` (``"train"`` or ``"test"``)."""
        return getattr(self, val.choice("split", split, list(SPLITS)))

    @property
    def radius_bound(self) -> float:
        """The largest obstacle radius either split draws [m] (``observation.max_obstacle_radius``)."""
        return max(self.train.obstacle_radius[1], self.test.obstacle_radius[1])

    @property
    def extent(self) -> float:
        """A bound on ``|x|`` and ``|y|`` of every path point, start position and obstacle [m]
        (every path starts at the origin)."""
        spacing = max(self.train.spacing[1], self.test.spacing[1])
        shape = max(float(np.abs(shape_points(s, self.m, spacing)).max()) for s in self.shapes)
        return float(self.path_length[1] + 1.3 * shape * (1.0 + 2.0 * self.jitter) + 1.5)




SAFETY_FILTERS: tuple[str, ...] = ("none", "barrier")
#: Platform presets (:mod:`formation_envs.presets`): ``scenarios.get(name, preset=...)``.
PRESETS: tuple[str, ...] = ("robotarium",)


@dataclass(frozen=True)
class BarrierConfig:
    r"""The unicycle barrier certificate's parameters (``safety="barrier"``), as the
    Robotarium's ``rps`` names them (``create_unicycle_barrier_certificate_with_boundary``;
    the math is in :mod:`formation_envs.safety` and docs/method.md).

    Attributes:
        gain: Barrier gain :math:`\gamma` (how fast robots may approach each other and the
            walls) [1/(m^4 s)], > 0.
        safety_radius: Centre distance the robots keep [m], >= 0.12 (``rps`` refuses less).
        projection_distance: How far ahead of each robot its single-integrator point sits
            [m], in (0, 0.5].
        magnitude_limit: Cap on each point's velocity before the QP [m/s], in (0, 10]
            (the Robotarium's 0.2 by default: raise it for faster scenarios, whose robots
            it would otherwise slow to 0.2 m/s).
        obstacles: Also keep every robot off every obstacle of its task (not in rps, whose
            arena has none): one more row per robot and obstacle (docs/method.md §17).
        obstacle_margin: With ``obstacles``, the gap each robot's body keeps from every
            obstacle's edge [m], in [0, 1].
        disturbance_bound: How fast a robot may move beyond what its controls command
            (drift, actuation noise) [m/s], in [0, 1]: every row is tightened so that the
            barrier holds under any such motion (0: rps's rows).
    """

    gain: float = 100.0
    safety_radius: float = 0.12
    projection_distance: float = 0.05
    magnitude_limit: float = 0.2
    obstacles: bool = False
    obstacle_margin: float = 0.02
    disturbance_bound: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "gain", val.positive("barrier.gain", self.gain))
        set_(self, "safety_radius", val.real("barrier.safety_radius", self.safety_radius,
                                             low=0.12, high=10.0))
        set_(self, "projection_distance", val.real(
            "barrier.projection_distance", self.projection_distance, low=0.0, high=0.5,
            low_inclusive=False))
        set_(self, "magnitude_limit", val.real("barrier.magnitude_limit", self.magnitude_limit,
                                               low=0.0, high=MAX_MAGNITUDE,
                                               low_inclusive=False))
        set_(self, "obstacles", val.boolean("barrier.obstacles", self.obstacles))
        set_(self, "obstacle_margin", val.real("barrier.obstacle_margin", self.obstacle_margin,
                                               low=0.0, high=1.0))
        set_(self, "disturbance_bound", val.real(
            "barrier.disturbance_bound", self.disturbance_bound, low=0.0,
            high=MAX_DISTURBANCE))


def _arena(value: Any) -> tuple[float, float, float, float] | None:
    if value is None:
        return None
    box = val.array("arena", value, (4,))
    if not np.all(np.isfinite(box)) or box[0] >= box[1] or box[2] >= box[3]:
        raise ValueError(f"arena: expected finite (x_min, x_max, y_min, y_max) with x_min < "
                         f"x_max and y_min < y_max [m], got {tuple(box.tolist())}")
    return (float(box[0]), float(box[1]), float(box[2]), float(box[3]))


def _obstacles(value: Any) -> tuple[tuple[float, float, float], ...]:
    if value is None or (isinstance(value, (list, tuple)) and len(value) == 0):
        return ()
    arr = val.array("obstacles", value, (None, 3))
    if np.any(arr[:, 2] < 0):
        k = int(np.argmax(arr[:, 2] < 0))
        raise ValueError(f"obstacles[{k}]: radius must be >= 0, got {arr[k, 2]:g}")
    return val.as_tuple(arr)


@dataclass(frozen=True)
class ScenarioConfig:
    """A complete, validated scenario.

    Attributes:
        name: Scenario name (``formation_envs.scenarios.names()``).
        formation: The formation constraint function :math:`F` (``m`` robots).
        path: The leader's path :math:`p_0(s)`.
        initial_poses: ``(m, 3)`` nominal starting poses (x [m], y [m], phi [rad]).
        gains: The paper's gains (:class:`Gains`).
        dt: Environment time step [s], controls are held constant over it.
        substeps: RK4 substeps per step for the leader and reference dynamics.
        precision: Floating-point type of the simulation, ``"float64"`` (default:
            the paper's properties hold to ~1e-12) or ``"float32"`` (about twice
            the throughput in large batches; properties hold to ~1e-5).
        v_max: Speed limit ``|v| <= v_max`` [m/s]; ``inf`` = unsaturated.
        omega_max: Turn-rate limit ``|omega| <= omega_max`` [rad/s]; ``inf`` = unsaturated.
        obstacles: Circular obstacles ``((x [m], y [m], radius [m]), ...)``.
        obstacle_activation: The avoidance term acts within this distance of an
            obstacle's surface [m] (centre distance ``d < radius + obstacle_activation``).
        obstacle_gain: Scale :math:`\\kappa` of the avoidance weight
            :math:`w_{oa}(d) = \\kappa/d^2` (paper: 1) [m²/s].
        robot_radius: Body radius of each robot for collisions and clearances [m].
        init_position_noise: Each start position is perturbed uniformly in
            ``±init_position_noise`` per axis at reset [m].
        init_heading_noise: Each start heading is perturbed uniformly in ``±init_heading_noise`` [rad].
        obstacle_jitter: Each obstacle's centre is shifted uniformly in ``±obstacle_jitter``
            per axis at every reset, drawn per env after its start noise [m] (0, default: the
            obstacles stay where ``obstacles`` puts them). A training distribution that moves
            the obstacles about, so a policy cannot learn where to swerve by heart; the envs
            of one batch then hold different obstacles (rows of the simulator's tables). No
            effect without obstacles; fixed scenarios only (``procedural`` draws its own).
        max_cycles: Episode truncation length [steps].
        terminate_on_collision: End the episode when any robot collides.
        arena: ``(x_min, x_max, y_min, y_max)`` walls [m], or ``None`` (an open plane). A
            robot's centre distance to the nearest wall enters the obstacle reward terms
            like an obstacle's clearance (a centre outside the arena counts as a contact
            there), and every start must lie inside it.
        terminate_outside_arena: End the episode when any robot's centre leaves the arena.
        wheel_speed_limit: Wheel speed limit :math:`w_{max}` [rad/s] of a differential
            drive; finite, it makes the feasible controls the diamond
            :math:`|v| + (l/2)|\\omega| \\le r w_{max}` inside the ``v_max``/``omega_max`` box
            (:func:`formation_envs.dynamics.wheel_saturate`); ``inf`` (default): none.
        wheel_radius: :math:`r` [m] (used with a finite ``wheel_speed_limit``).
        base_length: Axle length :math:`l` [m] (used with a finite ``wheel_speed_limit``).
        safety: ``"none"`` (default) or ``"barrier"``: filter the saturated controls
            through the unicycle barrier certificate (:mod:`formation_envs.safety`) inside
            every step, with the arena's walls as its boundary when there is one.
        barrier: The certificate's parameters (:class:`BarrierConfig`).
        invalid_actions: ``"raise"`` refuses NaN/inf actions; ``"zero"`` replaces
            them by 0 and counts them in ``info["invalid_actions"]``.
        action_mode: How the env views read a robot's action :math:`a \\in [-1, 1]^2`.
            ``"direct"`` (default): the controls themselves,
            :math:`u = a \\odot (v_{max}, \\omega_{max})`. ``"residual"``: a bounded
            correction of Algorithm III.1's controls :math:`u_{III.1}` (computed from the
            robot's own, measured observation),
            :math:`u = \\mathrm{sat}(u_{III.1} + \\beta\\, a \\odot (v_{max}, \\omega_{max}))`,
            so ``a = 0`` is the paper's controller (:mod:`formation_envs.actors`).
            ``"increment"``: a bounded change of the robot's last commanded controls
            :math:`u_{t-1}` (the observation's ``last_action``, 0 after a reset),
            :math:`u_t = \\mathrm{sat}(u_{t-1} + \\beta\\, a \\odot (v_{max}, \\omega_{max}))`,
            so ``a = 0`` holds the controls and a policy cannot switch them faster than
            :math:`\\beta` of the limits per step (no expert in the loop). ``"lowpass"``:
            the controls steered towards the action's through a first-order filter,
            :math:`u_t = \\mathrm{sat}(u_{t-1} + \\beta\\,(a \\odot (v_{max}, \\omega_{max}) - u_{t-1}))`
            (:mod:`formation_envs.actions`).
        residual_scale: :math:`\\beta`, the residual's reach as a fraction of the control
            limits, in (0, 2]: around Algorithm III.1's controls (``"residual"``) or around
            the last command, the largest change per step (``"increment"``); with
            ``"lowpass"`` the filter's share of the new action, in (0, 1] [1].
        noise: Measurement and actuation noise (:class:`NoiseConfig`; default none).
        disturbance: ``(vx, vy)`` constant drift [m/s] added to every robot's world
            velocity, :math:`\\dot x_i = v_i(\\cos\\varphi_i, \\sin\\varphi_i) + d`
            (default none). The controllers do not know it.
        split: ``"train"`` (the scenario's nominal distribution) or ``"test"`` (its
            held-out conditions); set through ``scenarios.get(name, split=...)``,
            recorded here.
        preset: ``None``, or the platform preset the task was refitted to
            (``"robotarium"``, :mod:`formation_envs.presets`); set through
            ``scenarios.get(name, preset=...)``, recorded here.
        procedural: For the ``procedural`` scenario, the generator that draws a new
            task at every reset (:class:`formation_envs.procedural.ProceduralSpec`);
            ``None`` for fixed scenarios.
        rewards: Reward weights (:class:`RewardWeights`).
        observation: Observation options (:class:`ObservationConfig`).
        description: One paragraph for the docs.
    """

    name: str
    formation: Formation
    path: Path
    initial_poses: tuple[tuple[float, float, float], ...]
    gains: Gains = field(default_factory=Gains)
    dt: float = 0.05
    substeps: int = 1
    precision: str = "float64"
    v_max: float = 2.0
    omega_max: float = 4.0
    obstacles: tuple[tuple[float, float, float], ...] = ()
    obstacle_activation: float = 0.5
    obstacle_gain: float = 0.3
    robot_radius: float = 0.05
    init_position_noise: float = 0.0
    init_heading_noise: float = 0.0
    obstacle_jitter: float = 0.0
    max_cycles: int = 1000
    terminate_on_collision: bool = False
    arena: tuple[float, float, float, float] | None = None
    terminate_outside_arena: bool = False
    wheel_speed_limit: float = math.inf
    wheel_radius: float = 0.016
    base_length: float = 0.105
    safety: str = "none"
    barrier: BarrierConfig = field(default_factory=BarrierConfig)
    invalid_actions: str = "raise"
    action_mode: str = "direct"
    residual_scale: float = 0.25
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    disturbance: tuple[float, float] = (0.0, 0.0)
    split: str = "train"
    preset: str | None = None
    procedural: ProceduralSpec | None = None
    rewards: RewardWeights = field(default_factory=RewardWeights)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {self.name!r}")
        if not isinstance(self.formation, Formation):
            raise ValueError("formation: expected a formation_envs.formations.Formation")
        if not isinstance(self.path, Path):
            raise ValueError("path: expected a formation_envs.paths.Path")
        for name, cls in (("gains", Gains), ("rewards", RewardWeights),
                          ("observation", ObservationConfig), ("noise", NoiseConfig),
                          ("barrier", BarrierConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}: expected a {cls.__name__}")
        m = self.formation.m
        poses = val.array("initial_poses", self.initial_poses, (m, 3))
        set_ = object.__setattr__
        set_(self, "initial_poses", val.as_tuple(poses))
        set_(self, "dt", val.real("dt", self.dt, low=0.0, high=10.0, low_inclusive=False))
        set_(self, "substeps", val.integer("substeps", self.substeps, low=1, high=1000))
        val.choice("precision", self.precision, ["float64", "float32"])
        set_(self, "v_max", val.positive("v_max", self.v_max, allow_inf=True))
        set_(self, "omega_max", val.positive("omega_max", self.omega_max, allow_inf=True))
        set_(self, "obstacles", _obstacles(self.obstacles))
        set_(self, "obstacle_activation", val.nonnegative("obstacle_activation",
                                                          self.obstacle_activation))
        set_(self, "obstacle_gain", val.nonnegative("obstacle_gain", self.obstacle_gain))
        set_(self, "robot_radius", val.nonnegative("robot_radius", self.robot_radius))
        set_(self, "init_position_noise", val.nonnegative("init_position_noise",
                                                          self.init_position_noise))
        set_(self, "init_heading_noise", val.real("init_heading_noise", self.init_heading_noise,
                                                  low=0.0, high=math.pi))
        set_(self, "obstacle_jitter", val.real("obstacle_jitter", self.obstacle_jitter,
                                               low=0.0, high=10.0))
        set_(self, "max_cycles", val.integer("max_cycles", self.max_cycles, low=1))
        set_(self, "terminate_on_collision", val.boolean("terminate_on_collision",
                                                         self.terminate_on_collision))
        set_(self, "arena", _arena(self.arena))
        set_(self, "terminate_outside_arena", val.boolean("terminate_outside_arena",
                                                          self.terminate_outside_arena))
        set_(self, "wheel_speed_limit", val.positive("wheel_speed_limit", self.wheel_speed_limit,
                                                     allow_inf=True))
        set_(self, "wheel_radius", val.real("wheel_radius", self.wheel_radius, low=0.0,
                                            high=1.0, low_inclusive=False))
        set_(self, "base_length", val.real("base_length", self.base_length, low=0.0, high=2.0,
                                           low_inclusive=False))
        val.choice("safety", self.safety, list(SAFETY_FILTERS))
        if self.terminate_outside_arena and self.arena is None:
            raise ValueError("terminate_outside_arena: needs an arena (set arena = (x_min, "
                             "x_max, y_min, y_max))")
        val.choice("invalid_actions", self.invalid_actions, ["raise", "zero"])
        val.choice("action_mode", self.action_mode, list(ACTION_MODES))
        set_(self, "residual_scale", val.real("residual_scale", self.residual_scale,
                                              low=0.0, high=2.0, low_inclusive=False))
        if self.action_mode == "lowpass" and self.residual_scale > 1.0:
            raise ValueError(f"residual_scale: must lie in (0, 1] with action_mode='lowpass' "
                             f"(the filter's share of the new action), got "
                             f"{self.residual_scale:g}")
        drift = val.array("disturbance", self.disturbance, (2,))
        if np.hypot(*drift) > 10.0:
            raise ValueError(f"disturbance: |d| must be <= 10 m/s, got {np.hypot(*drift):g}")
        set_(self, "disturbance", (float(drift[0]), float(drift[1])))
        val.choice("split", self.split, list(SPLITS))
        if self.preset is not None:
            val.choice("preset", self.preset, list(PRESETS))
        if self.procedural is not None and not isinstance(self.procedural, ProceduralSpec):
            raise ValueError("procedural: expected a formation_envs.procedural.ProceduralSpec "
                             "or None")
        if self.procedural is not None and self.obstacle_jitter > 0:
            raise ValueError(f"obstacle_jitter: must be 0 for a procedural scenario (it draws "
                             f"its own obstacles), got {self.obstacle_jitter:g}")
        if not isinstance(self.description, str):
            raise ValueError("description: expected a string")
        if math.isinf(self.v_max) and self.gains.gamma * self.dt >= 2.0:
            raise ValueError(
                f"gains.gamma: with unlimited v_max the zero-order-hold loop v = gamma * rho "
                f"diverges unless gamma * dt < 2 (got gamma = {self.gains.gamma:g}, dt = "
                f"{self.dt:g}); lower gamma or dt, or set a finite v_max"
            )
        nn = self.observation.n_neighbors
        if nn is not None and nn > m - 1 and not self.observation.neighbor_mask:
            raise ValueError(f"observation.n_neighbors: must be in [0, m - 1 = {m - 1}], got "
                             f"{nn} (observation.neighbor_mask = True pads the empty slots)")
        self._check_start_clear(poses)
        self._check_start_inside(poses)

    def _check_start_inside(self, poses: np.ndarray) -> None:
        """Every start, even after the worst start noise, lies inside the arena."""
        if self.arena is None:
            return
        x0, x1, y0, y1 = self.arena
        noise = self.init_position_noise
        gap = np.minimum.reduce([poses[:, 0] - noise - x0, x1 - poses[:, 0] - noise,
                                 poses[:, 1] - noise - y0, y1 - poses[:, 1] - noise])
        if np.any(gap < 0.0):
            i = int(np.argmin(gap))
            raise ValueError(f"arena: the start of robot {i} ({poses[i, 0]:.3g}, "
                             f"{poses[i, 1]:.3g}) m, +- init_position_noise = {noise:.3g} m, "
                             f"leaves the arena {self.arena}")

    def _check_start_clear(self, poses: np.ndarray) -> None:
        """Obstacles must not cover any start pose, even after the worst start noise and
        obstacle jitter."""
        if not self.obstacles:
            return
        obs = np.asarray(self.obstacles)
        margin = self.robot_radius + math.sqrt(2.0) * (self.init_position_noise
                                                       + self.obstacle_jitter)
        d = np.linalg.norm(poses[:, None, :2] - obs[None, :, :2], axis=-1) - obs[None, :, 2]
        if np.any(d <= margin):
            i, k = np.unravel_index(int(np.argmin(d - margin)), d.shape)
            reach = ("(init_position_noise + obstacle_jitter)" if self.obstacle_jitter > 0
                     else "init_position_noise")
            raise ValueError(
                f"obstacles[{k}]: covers the start of robot {i} (clearance {d[i, k]:.3g} m must "
                f"exceed robot_radius + sqrt(2) * {reach} = {margin:.3g} m)"
            )

    # -- derived quantities ------------------------------------------------------------------

    @property
    def m(self) -> int:
        """Number of robots."""
        return self.formation.m

    @property
    def wheel_limit(self) -> float:
        """:math:`r w_{max}` [m/s]: the speed of a robot driving straight at full wheel speed
        (``inf`` without a wheel speed limit)."""
        return self.wheel_radius * self.wheel_speed_limit

    @property
    def half_base(self) -> float:
        """:math:`l/2` [m], the turn rate's weight in the wheel-speed diamond."""
        return 0.5 * self.base_length

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    @property
    def n_neighbors(self) -> int:
        """Observed neighbours per robot."""
        nn = self.observation.n_neighbors
        return min(self.m - 1, 8) if nn is None else nn

    @property
    def n_neighbor_flags(self) -> int:
        """``neighbor_present`` slots per robot observation (0 without the mask)."""
        return self.n_neighbors if self.observation.neighbor_mask else 0

    @property
    def n_observed_obstacles(self) -> int:
        """Obstacle slots per robot observation."""
        no = self.observation.n_obstacles
        return self.n_obstacles if no is None else no

    @property
    def action_scale(self) -> np.ndarray:
        """``(2,)`` physical controls at normalised action ±1: ``(v_max, omega_max)``.

        Raises:
            ValueError: if a limit is infinite (the environments' normalised
                action space needs finite limits).
        """
        if not (math.isfinite(self.v_max) and math.isfinite(self.omega_max)):
            raise ValueError(
                "v_max / omega_max: the environments map actions in [-1, 1] onto the control "
                f"limits, which must be finite (got v_max = {self.v_max}, omega_max = "
                f"{self.omega_max}); unsaturated runs are available through simulate()"
            )
        return np.array([self.v_max, self.omega_max])


# ----------------------------------------------------------------------------------------------
# Overrides
# ----------------------------------------------------------------------------------------------


class UnknownConfigKeyError(ValueError, TypeError):
    """An override names a field the config does not have.

    Both a :class:`ValueError` (what every invalid configuration raises here) and a
    :class:`TypeError` (what Python raises for an unexpected keyword argument, and what
    clients such as TorchRL's ``GymEnv`` probe for when they try optional keywords).
    """


def _replace(obj: Any, overrides: Mapping[str, Any], prefix: str) -> Any:
    """``dataclasses.replace`` with nested dicts, refusing unknown keys."""
    if not dataclasses.is_dataclass(obj):
        raise ValueError(f"{prefix}: cannot be overridden field by field; pass a whole object")
    fields = {f.name: f for f in dataclasses.fields(obj) if f.init}
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            allowed = ", ".join(sorted(fields))
            raise UnknownConfigKeyError(
                f"{dotted}: unknown configuration key (unexpected keyword argument {key!r}; "
                f"allowed: {allowed})"
            )
        current = getattr(obj, key)
        if isinstance(value, Mapping) and dataclasses.is_dataclass(current):
            changes[key] = _replace(current, value, dotted)
        else:
            changes[key] = value
    try:
        return dataclasses.replace(obj, **changes)
    except TypeError as exc:  # e.g. a dataclass without defaults given a partial dict
        raise ValueError(f"{prefix or 'config'}: {exc}") from exc


def with_overrides(config: ScenarioConfig, **overrides: Any) -> ScenarioConfig:
    """A new validated config with fields replaced.

    Keyword names are the config's fields; nested groups (``gains``,
    ``rewards``, ``observation``, and the dataclass-valued ``path`` and
    ``formation``) may be given as dicts of their own fields, or as whole
    objects. Changing the number of robots via ``formation`` without new
    ``initial_poses`` is refused by validation.

    Example:
        ``with_overrides(cfg, gains={"gamma": 5.0}, dt=0.01, obstacles=[(1.5, 0.0, 0.2)])``

    Raises:
        ValueError: unknown key or invalid value (message names the dotted field).
    """
    if "split" in overrides and overrides["split"] != config.split:
        raise ValueError(
            f"split: a config's split is chosen when it is built: use "
            f"formation_envs.scenarios.get({config.name!r}, split={overrides['split']!r}) "
            f"(allowed: {', '.join(SPLITS)})"
        )
    if "preset" in overrides and overrides["preset"] != config.preset:
        raise ValueError(
            f"preset: a config's preset is chosen when it is built (it refits the task): use "
            f"formation_envs.scenarios.get({config.name!r}, preset={overrides['preset']!r}) "
            f"(known: {', '.join(PRESETS)})"
        )
    return _replace(config, overrides, "")
