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

Env ``b``'s task is a row of the simulator's tables (:class:`~formation_envs.sim.TaskTables`),
so one compiled step runs ``B`` different tasks; ``sim.tasks[b]`` is the same task as an
ordinary validated :class:`~formation_envs.config.ScenarioConfig` (built when first read,
through the public path and formation classes: :func:`task_config`), and a batch-1
:class:`~formation_envs.sim.FormationSim` of it runs exactly as env ``b`` does. The
observation shapes never change: ``m - 1`` neighbour slots, ``max_obstacles`` obstacle slots
(empty ones flagged absent) and one ``observation.max_obstacle_radius`` (the largest radius
either split draws).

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
  ``ProceduralSpec.blocking_obstacles`` (0 by default) turns this rule round for that
  share of the obstacles: they must lie across a track (some track, for some of the five
  turns, passes through the obstacle), a training distribution for policies that should
  get round obstacles on their way, as in the fixed scenarios with obstacles;
* the path's measured :math:`\kappa_{max}` lies in the split's range.
* where the config has an ``arena`` (the ``robotarium`` preset): the task's bounding box
  (the path's points with the formation's disc around each, the starts after the worst
  start noise, the obstacles) fits inside the arena with ``arena_margin`` to spare; the
  accepted task is then moved to the arena's centre.

**Scale.** The generator's own fixed lengths (the sine's 3-6 m wavelengths, the ±0.1 m
start jitter, the obstacle distances above, ``OBSTACLE_GAP``, ``TRACK_MARGIN``, the
smallest round curvature) are multiples of ``ProceduralSpec.unit`` (1 m by default): a
spec whose length ranges and unit are scaled by ``k`` (curvatures by ``1/k``), in a config
whose robot radius and start noise scale too, draws the same tasks scaled by ``k``
(tests/test_presets.py). The ``robotarium`` preset builds on this
(:mod:`formation_envs.presets`).

Measured with ``benchmarks/procedural_expert.py`` (seeds 0-499 of each split): the
expert finishes 500 of 500 draws on both splits (the leader reaches the path's end
before ``max_cycles``) with no collision; the smallest obstacle clearance is 0.17 m
(train) / 0.15 m (test), the smallest gap between robot bodies 0.30 m / 0.43 m; a
reset rejects 0.24 (train) / 0.78 (test) draws on average (at most 8).
``tests/test_procedural.py`` checks 12 draws per split (500 with ``-m slow``).

**Speed.** The draw is compiled (:func:`draw_into`: path, formation, start poses and
obstacles, the rejections included, written straight into the env's table rows); a reset of
``B`` envs is one call of it (:func:`draw_parallel`, over numba's threads, from
:data:`~formation_envs.jit.PARALLEL_MIN_ENVS` envs on) plus a few vectorised numpy
operations, and the draws call the envs' generators through their C bit generators
(:func:`~formation_envs.jit.bitgen_address`), so the streams are numpy's. Measured with
``benchmarks/bench_envs.py`` (``--measure reset 1 1024 procedural``, 2 threads, on the shared
2-core machine): a reset of 1024 envs takes about 50 ms (it took 2.2-2.6 s when the draw was
Python: about 2 ms per env, most of it building the configs and paths), about the time of 100
steps of that batch (``--measure core 1.5 1024 float64 procedural``: 1.9-2.2 million env-steps/s
beside it). Serial, a draw costs about 90 µs (train) / 150 µs (test), nearly all of it the
path samples (each pass evaluates the path, its speed and curvature at ``PATH_SAMPLES``
points; a sine or lemniscate takes two passes, a spline one per fixed-point step). The
arithmetic is the Python draw's, operation for operation (see the comment above
:data:`F_LENGTH`): on 5500 seeds of both splits (m = 2, 4, 6) no decision differs from it and
96 % of the draws are bit-identical, the rest (waypoint splines, some curvatures) within
5e-15 relative.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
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
from .formations import centre, pack_rigid, point_distances, rigid_error_unit, rigid_weight, shape_into
from .jit import bitgen_address, c_pow, fma, integers, kernel, raise_callback_error, uniform
from .paths import (
    MIN_PATH_SPEED,
    circle_params,
    lemniscate_params,
    path_at,
    placed_params,
    sine_params,
    spline_params,
    spline_segment_at,
)
from .rewards import packed_weights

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
# Drawing one task: compiled
# ----------------------------------------------------------------------------------------------

# The draw reproduces, operation for operation, what numpy and CPython computed when the
# draw was Python, so that every seed draws the task it drew then: the generator's calls in
# the same order with the same arguments (through its C bit generator: jit.uniform,
# jit.integers); numpy's linspace, sequential cumsum, interp, mean and norm orders and its
# hypot (the C library's, glibc's algorithm inlined: _c_hypot); CPython's math.hypot
# (_py_hypot) and float ** 2 (c_pow); the fused multiply-adds of numpy's @ on the 2 x 2
# rotations (fma); LAPACK's dgesv and dsyevd for the spline and the stiffness (numba calls
# the routines numpy calls). One exception: the curvature's speed ** 3 was numpy's
# vectorised pow (Intel SVML on AVX-512 machines), which is not correctly rounded and which
# no C library reproduces; the draw uses the correctly rounded cube (_cube), which agrees
# with it on about 95 % of samples, so a measured curvature can differ in its last bit and,
# through the waypoint iteration, a waypoint spline by about as little. Shortcuts never
# change a decision: a draw is abandoned as soon as its rejection is certain (only the last
# draw's reason is reported), and minima of distances are taken over squares (sqrt rounds
# monotonically).

#: Columns of a draw's float record (``drawn_f[b]``): drawn length [m], measured largest
#: curvature [1/m], length along the curve [m], spacing [m], relative jitter, the last
#: rejection's number, the path's end ``L`` (path parameter), the formation's error unit
#: (:meth:`~formation_envs.formations.Formation.scaled_value`), the leader's start ``(x, y)``
#: [m], 6 path parameters (kind-specific: :func:`_task_path`), 5 waypoints ``(x, y)`` [m],
#: the shift that centred the task in the arena ``(x, y)`` [m] (0 without an arena), then
#: the formation's ``m`` points ``(x, y)`` [m].
(F_LENGTH, F_CURVATURE, F_ARC_LENGTH, F_SPACING, F_JITTER, F_REASON, F_END, F_UNIT, F_LEADER,
 F_PATH, F_WAYPOINTS, F_SHIFT, F_POINTS) = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 16, 26, 28)
#: Columns of a draw's int record (``drawn_i[b]``): path kind (index into
#: :data:`PATH_KINDS`), shape (index into :data:`SHAPE_KINDS`), rejections, obstacles,
#: waypoints, then where the task sits in its table rows (:func:`~formation_envs.sim.pack`'s
#: layout): ``path_at``'s kind, the ends of the path's, the formation's and the obstacles'
#: floats and of the formation's ints.
(I_KIND, I_SHAPE, I_REJECTIONS, I_OBSTACLES, I_WAYPOINTS, I_PATH_CODE, I_PATH_F1, I_FORM_F1,
 I_OBST_F1, I_FORM_I1, DRAWN_INTS) = range(11)
#: Entries of the draw's float parameters (:func:`draw_parameters`): ranges ``(lo, hi)``,
#: the generator's length unit, whether the task must fit an arena, the arena
#: ``(x_min, x_max, y_min, y_max)`` and the margin kept from its walls [m], and the share of
#: obstacles placed across a reference track (``ProceduralSpec.blocking_obstacles``).
(S_LENGTH, S_CURVATURE, S_SPACING, S_RADIUS, S_JITTER, S_ROBOT_RADIUS, S_NOISE, S_ACTIVATION,
 S_STIFFNESS, S_LEADER_RATIO, S_FORMATION_SCALE, S_UNIT, S_FIT, S_ARENA, S_MARGIN, S_BLOCKING,
 SPEC_FLOATS) = (0, 2, 4, 6, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 21, 22, 23)
#: Negative results of :func:`draw_into`: the last draw's rejection rule.
CURVATURE_RULE, START_GAP_RULE, OBSTACLE_RULE, SPEED_RULE, ARENA_RULE = -1, -2, -3, -4, -5
#: Most waypoints of a drawn spline, and the most float parameters of a drawn path.
MAX_WAYPOINTS = 5
PATH_FLOATS = MAX_WAYPOINTS + 8 * (MAX_WAYPOINTS - 1)
#: The stiffness of every drawn formation and its leader-to-pair weight ratio
#: (:func:`~formation_envs.formations.rigid_with_stiffness`'s defaults).
TARGET_STIFFNESS, LEADER_RATIO = 20.0, 2.0
_STRAIGHT, _SINE, _ARC, _LEMNISCATE, _WAYPOINTS = range(5)  # indices into PATH_KINDS
_T27 = 134217729.0  # 2**27 + 1: Veltkamp-Dekker splitting


def table_widths(m: int, max_obstacles: int, n_weights: int) -> tuple[int, int]:
    """Widths of the float and int table rows that hold any draw of ``m`` robots and up to
    ``max_obstacles`` obstacles (:func:`~formation_envs.sim.pack`'s layout)."""
    edges = m * (m - 1) // 2 + m
    return PATH_FLOATS + 2 * edges + 3 * max_obstacles + n_weights, 2 + 2 * edges


#: glibc's hypot (2.35 on): its common range, and its kernel's correction (Borges 2019)
_HYPOT_LARGE, _HYPOT_TINY, _HYPOT_EPS = 2.0**511, 2.0**-459, 2.0**-54


@kernel(inline=True)
def _c_hypot(x: float, y: float) -> float:
    """The C library's ``hypot(x, y)`` (numpy's), inlined: for ``ax = max(|x|, |y|) <=
    2^511``, ``ay = min(...) >= 2^-459`` and ``ay > 2^-54 ax`` the root
    ``h = sqrt(ax^2 + ay^2)`` with one Newton-like correction ``h -= (t1 + t2) / (2 h)``
    of its rounding error (C. F. Borges, "An improved algorithm for hypot(a, b)", 2019),
    the operations glibc 2.35 and later do, so the same bits; any other input calls the
    library. The draw's path speed takes about a quarter of a reset through the library
    call (a function call per sample, which keeps the loop from overlapping samples)."""
    x, y = abs(x), abs(y)
    ax, ay = (y, x) if x < y else (x, y)
    if not (ax <= _HYPOT_LARGE and ay >= _HYPOT_TINY and ay > ax * _HYPOT_EPS):
        return math.hypot(x, y)  # huge, tiny, widely varying or non-finite: the library's
    h = math.sqrt(ax * ax + ay * ay)
    if h <= 2.0 * ay:
        delta = h - ay
        t1 = ax * (2.0 * delta - ax)
        t2 = (delta - 2.0 * (ax - ay)) * delta
    else:
        delta = h - ax
        t1 = 2.0 * delta * (ax - 2.0 * ay)
        t2 = (4.0 * delta - ay) * ay + delta * delta
    return h - (t1 + t2) / (2.0 * h)


@kernel(inline=True)
def _py_hypot(x: float, y: float) -> float:
    """CPython 3.11's ``math.hypot(x, y)`` (``vector_norm``: power-of-two scaling,
    Veltkamp-Dekker squares, compensated sums, a differential correction of the root);
    the C library's ``hypot`` (numpy's) rounds differently in about 0.6 % of cases."""
    x, y = abs(x), abs(y)
    top = max(x, y)
    if math.isinf(top):
        return top
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if top == 0.0:
        return top
    exponent = math.frexp(top)[1]
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if exponent < -1023:  # pragma: no cover - subnormal lengths
        for v in (x / top, y / top):
            v = v * v
            old = csum
            csum += v
            frac1 += (old - csum) + v
        return top * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -exponent)
    for v in (x * scale, y * scale):
        t = v * _T27
        hi = t - (t - v)
        lo = v - hi
        sq = hi * hi
        old = csum
        csum += sq
        frac1 += (old - csum) + sq
        sq = 2.0 * hi * lo
        old = csum
        csum += sq
        frac2 += (old - csum) + sq
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * _T27
    hi = t - (t - h)
    lo = h - hi
    sq = -hi * hi
    old = csum
    csum += sq
    frac1 += (old - csum) + sq
    sq = -2.0 * hi * lo
    old = csum
    csum += sq
    frac2 += (old - csum) + sq
    sq = -lo * lo
    old = csum
    csum += sq
    frac3 += (old - csum) + sq
    v = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + v / (2.0 * h)) / scale


@kernel(inline=True)
def _interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """``numpy.interp(x, xp, fp)`` of a scalar ``x`` (``xp`` increasing)."""
    n = xp.shape[0]
    if x > xp[n - 1] or x == xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    j, hi = 0, n - 1  # the last j with xp[j] <= x
    while hi - j > 1:
        mid = (j + hi) // 2
        if xp[mid] <= x:
            j = mid
        else:
            hi = mid
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if math.isnan(out):  # pragma: no cover - as numpy: try the other end
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@kernel(inline=True)
def _cube(x: float) -> float:
    """``x ** 3`` correctly rounded (the product as a double-double through fused
    multiply-adds)."""
    square = x * x
    square_lo = fma(x, x, -square)
    cube = x * square
    return cube + (fma(x, square, -cube) + x * square_lo)


#: ``_geometry``'s curvature modes: none, the largest only, every sample's.
NO_CURVATURE, LARGEST_CURVATURE, EVERY_CURVATURE = 0, 1, 2
_BELOW = 1.0 - 2.0**-50  # see _geometry


@kernel(inline=True)
def _sample(kind: int, pf: np.ndarray, pi: np.ndarray, s: float, buf: np.ndarray, seg: int
            ) -> tuple:
    """:func:`~formation_envs.paths.path_at` at ``s`` as ``(seg, x, y, x', y', x'', y'')``,
    a spline's segment ``seg`` walked on from the previous sample's (``s`` grows within a
    pass, which starts at ``seg = 0``) instead of searched: the same segment, the same bits."""
    if kind == paths.WAYPOINTS:
        while seg < pi[0] - 2 and pf[seg + 1] <= s:
            seg += 1
        px, py, dx, dy, ddx, ddy = spline_segment_at(pf, pi[0], seg, s)
        return seg, px, py, dx, dy, ddx, ddy
    px, py, dx, dy, ddx, ddy = path_at(kind, pf, pi, s, buf)
    return seg, px, py, dx, dy, ddx, ddy


@kernel(inline=True)
def _arc_to(i: int, s: np.ndarray, cum: np.ndarray, speed: float, previous: float) -> None:
    """``cum[i]``: the trapezoid rule's length up to sample ``i`` (numpy's sequential
    cumsum of ``0.5 (|p'_i| + |p'_{i-1}|) (s_i - s_{i-1})``)."""
    cum[i] = 0.0 if i == 0 else cum[i - 1] + (0.5 * (speed + previous)) * (s[i] - s[i - 1])


@kernel
def _geometry(kind: int, pf: np.ndarray, pi: np.ndarray, length: float, s: np.ndarray,
              cum: np.ndarray, kappa: np.ndarray, positions: np.ndarray, buf: np.ndarray,
              curvature: int, limit: float) -> tuple:
    r""":func:`path_geometry` into ``s``, ``cum`` and (``EVERY_CURVATURE``) ``kappa`` (each
    ``(n,)``), the path's points at every 8th sample into ``positions`` ``(ceil(n / 8), 2)``
    [m] (not with ``NO_CURVATURE``); returns ``(largest curvature [1/m] (0 with
    NO_CURVATURE), smallest speed, samples done)``. The pass stops after the first sample
    whose cumulative length (without curvature) or curvature (with it) exceeds ``limit``:
    what follows cannot change an interpolation at ``limit`` or a rejection for too much
    curvature.

    ``NO_CURVATURE`` is a loop of its own that reads only the path's first derivative (a
    sine path's then needs no sine, only the cosine). ``LARGEST_CURVATURE`` divides only
    where the sample can raise the maximum: a numerator ``|p' x p''|`` at most
    ``fl(fl(top * |p'|^3) (1 - 2^-50))`` bounds the quotient below ``top`` whatever the
    roundings, so the maximum is the one of every sample's, bit for bit. (A kernel of its
    own, as is :func:`_place_obstacles`: one compiled copy for all callers.)"""
    n = s.shape[0]
    step = length / (n - 1)
    top, slowest, previous = 0.0, math.inf, 0.0
    seg = 0
    # a straight path's derivative is its direction (pf[2], pf[3]) at every sample: its
    # speed and cube once, not per sample (the same bits)
    straight = kind == paths.STRAIGHT
    line_speed = _c_hypot(pf[2], pf[3]) if straight else 0.0
    line_cube = _cube(line_speed)
    if curvature == NO_CURVATURE:
        for i in range(n):
            s[i] = i * step if i < n - 1 else length
            seg, _, _, dx, dy, _, _ = _sample(kind, pf, pi, s[i], buf, seg)
            speed = line_speed if straight else _c_hypot(dx, dy)
            _arc_to(i, s, cum, speed, previous)
            previous = speed
            slowest = min(slowest, speed)
            if cum[i] > limit:
                return top, slowest, i + 1
        return top, slowest, n
    for i in range(n):
        s[i] = i * step if i < n - 1 else length
        seg, px, py, dx, dy, ddx, ddy = _sample(kind, pf, pi, s[i], buf, seg)
        if i % 8 == 0:
            positions[i // 8, 0], positions[i // 8, 1] = px, py
        speed = line_speed if straight else _c_hypot(dx, dy)
        _arc_to(i, s, cum, speed, previous)
        previous = speed
        slowest = min(slowest, speed)
        cross, cube = abs(dx * ddy - dy * ddx), line_cube if straight else _cube(speed)
        bound = top * cube
        if curvature == LARGEST_CURVATURE and bound > 1e-300 and cross <= bound * _BELOW:
            continue  # this sample's curvature is below top
        k = 0.0 if cross == 0.0 and cube > 0.0 else cross / cube  # +0.0 either way
        if curvature == EVERY_CURVATURE:
            kappa[i] = k
        top = max(top, k)
        if k > limit:
            return top, slowest, i + 1
    return top, slowest, n


@kernel(inline=True)
def _rotate(px: float, py: float, c: float, sn: float) -> tuple:
    """``(px, py) @ [[c, -sn], [sn, c]].T`` as numpy's ``@`` (OpenBLAS) rounds it: products
    accumulated by fused multiply-adds onto ``+0.0`` (which also fixes the sign of a zero)."""
    return fma(py, -sn, px * c + 0.0), fma(py, c, px * sn + 0.0)


@kernel(inline=True)
def _waypoints(n: int, lateral: np.ndarray, amp: float, scale: float, c: float, sn: float,
               out: np.ndarray) -> None:
    """The zig-zag ``(n, 2)``: points ``(i / (n - 1), amp lateral_i) scale`` turned by the
    heading ``(c, sn)``."""
    step = 1.0 / (n - 1)
    for i in range(n):
        x = i * step if i < n - 1 else 1.0
        out[i, 0], out[i, 1] = _rotate(x * scale, (amp * lateral[i]) * scale, c, sn)


@kernel(inline=True)
def _draw_path(g: int, kind: int, length: float, kappa: float, unit: float, pf: np.ndarray,
               pi: np.ndarray, path: np.ndarray, points: np.ndarray, lateral: np.ndarray,
               s: np.ndarray, cum: np.ndarray, kappa_s: np.ndarray, positions: np.ndarray,
               buf: np.ndarray) -> tuple:
    """A path of ``kind`` (index into :data:`PATH_KINDS`) from the origin, ``length`` [m]
    long, largest curvature ``kappa`` [1/m], drawn from the bit generator ``g`` (``unit``:
    the generator's length unit [m], ``ProceduralSpec.unit``): its kernel
    parameters into ``pf``, ``pi``, what builds it (:func:`_task_path`) into ``path (6,)``
    and ``points``. Returns ``(path_at's kind, its parameter floats, its end L, waypoints)``;
    no parameter floats: a spline whose speed vanished (refused)."""
    heading = uniform(g, -math.pi, math.pi)
    pi[0] = 0
    if kind == _STRAIGHT:
        placed_params(0.0, 0.0, heading, pf)
        path[0], path[1] = length, heading
        return paths.STRAIGHT, 4, length, 0
    if kind == _SINE:
        wavelength = uniform(g, 3.0 * unit, 6.0 * unit)
        k = 2.0 * math.pi / wavelength
        amplitude = (-1.0 if integers(g, 0, 2) == 0 else 1.0) * kappa / c_pow(k, 2.0)
        sine_params(0.0, 0.0, heading, amplitude, wavelength, pf)
        n = _geometry(paths.SINE, pf, pi, length, s, cum, kappa_s, positions, buf, NO_CURVATURE,
                      length)[2]
        cut = _interp(length, cum[:n], s[:n])
        path[0], path[1], path[2], path[3] = amplitude, wavelength, cut, heading
        return paths.SINE, 6, cut, 0
    if kind == _ARC:
        radius = 1.0 / max(kappa, MIN_ROUND_CURVATURE / unit)
        clockwise = integers(g, 0, 2) != 0
        start_angle = heading + (math.pi / 2 if clockwise else -math.pi / 2)
        cx, cy = -radius * math.cos(start_angle), -radius * math.sin(start_angle)
        laps = length / (2 * math.pi * radius)
        end = circle_params(cx, cy, radius, laps, start_angle, clockwise, pf)
        path[0], path[1], path[2], path[3] = radius, cx, cy, laps
        path[4], path[5] = start_angle, 1.0 if clockwise else 0.0
        return paths.CIRCLE, 5, end, 0
    if kind == _LEMNISCATE:
        size = 1.0 / max(kappa, MIN_ROUND_CURVATURE / unit)
        # one loop of the eight is longer than 4 * size (it spans 2 * size twice)
        turned = heading - math.pi / 4
        probe = lemniscate_params(0.0, 0.0, turned, size, length / (4.0 * size) + 0.5, pf)
        n = _geometry(paths.LEMNISCATE, pf, pi, probe, s, cum, kappa_s, positions, buf,
                      NO_CURVATURE, length)[2]
        laps = _interp(length, cum[:n], s[:n]) / (2 * math.pi)
        end = lemniscate_params(0.0, 0.0, turned, size, laps, pf)
        path[0], path[1], path[2] = size, laps, turned
        return paths.LEMNISCATE, 5, end, 0
    # waypoints: zig-zag offsets (alternating sides), so that growing them bends the spline
    n = integers(g, 3, 6)
    side = -1.0 if integers(g, 0, 2) == 0 else 1.0
    lateral[0] = 0.0
    for i in range(1, n):
        lateral[i] = (side if i % 2 else -side) * uniform(g, 0.4, 1.0)
    c, sn = math.cos(heading), math.sin(heading)
    pi[0] = n
    n_s = s.shape[0]
    # kappa_max * length does not change when the path is scaled: find the offsets that
    # give kappa * length on a unit chord (fixed-point steps, kappa_max ~ offsets), then
    # scale the path to the length
    target, amp = kappa * length, kappa * length / (4.0 * (n - 1) ** 2)
    for _ in range(8):
        _waypoints(n, lateral, amp, 1.0, c, sn, points)
        spline_params(points[:n], pf)
        top, slowest = _geometry(paths.WAYPOINTS, pf, pi, pf[n - 1], s, cum, kappa_s,
                                 positions, buf, LARGEST_CURVATURE, math.inf)[:2]
        if slowest <= MIN_PATH_SPEED:
            return paths.WAYPOINTS, 0, 0.0, n
        got = top * cum[n_s - 1]
        if target == 0.0 or got <= 0.0 or abs(got / target - 1.0) < 1e-3:
            break
        amp *= target / got
    _waypoints(n, lateral, amp, length / cum[n_s - 1], c, sn, points)
    spline_params(points[:n], pf)
    return paths.WAYPOINTS, n + 8 * (n - 1), pf[n - 1], n


def draw_workspace_size(m: int, max_obstacles: int) -> int:
    """Floats of scratch one draw of ``m`` robots and up to ``max_obstacles`` obstacles needs
    (:func:`_draw_workspace`)."""
    n_tracks = 5 * ((PATH_SAMPLES + 7) // 8) * m + 5 * m
    edges = m * (m - 1) // 2 + m
    return (3 * PATH_SAMPLES + 6 + PATH_FLOATS + 6 + 3 * MAX_WAYPOINTS + (2 * m + 1) * 2
            + 7 * m + 4 * max_obstacles + 2 * n_tracks + 2 * ((PATH_SAMPLES + 7) // 8)
            + 2 * m * m + 2 * m + edges)


@kernel(inline=True)
def _draw_workspace(row: np.ndarray, m: int, k: int) -> tuple:
    """One draw's scratch as views of ``row`` (:func:`draw_workspace_size` floats)."""
    n_s, n_tracks = PATH_SAMPLES, 5 * ((PATH_SAMPLES + 7) // 8) * m + 5 * m
    o = 3 * n_s
    samples = row[:o].reshape((3, n_s))
    buf, pf, path = row[o:o + 6], row[o + 6:o + 6 + PATH_FLOATS], \
        row[o + 6 + PATH_FLOATS:o + 12 + PATH_FLOATS]
    o += 12 + PATH_FLOATS
    points = row[o:o + 2 * MAX_WAYPOINTS].reshape((MAX_WAYPOINTS, 2))
    lateral = row[o + 2 * MAX_WAYPOINTS:o + 3 * MAX_WAYPOINTS]
    o += 3 * MAX_WAYPOINTS
    work = row[o:o + 2 * (2 * m + 1)].reshape((2 * m + 1, 2))
    o += 2 * (2 * m + 1)
    planar = row[o:o + 6 * m].reshape((3, m, 2))  # formation points, start positions, slots
    phi = row[o + 6 * m:o + 7 * m]
    o += 7 * m
    radii, placed = row[o:o + k], row[o + k:o + 4 * k].reshape((k, 3))
    o += 4 * k
    tracks = row[o:o + 2 * n_tracks].reshape((n_tracks, 2))
    o += 2 * n_tracks
    positions = row[o:o + 2 * ((n_s + 7) // 8)].reshape(((n_s + 7) // 8, 2))
    o += 2 * ((n_s + 7) // 8)
    square = row[o:o + 2 * m * m].reshape((2, m, m))  # distances, weights
    leader = row[o + 2 * m * m:o + 2 * m * m + 2 * m].reshape((2, m))
    terms = row[o + 2 * m * m + 2 * m:o + 2 * m * m + 2 * m + m * (m - 1) // 2 + m]
    return (samples[0], samples[1], samples[2], buf, pf, path, points, lateral, work,
            planar[0], planar[1], planar[2], phi, radii, placed, tracks, positions, square[0],
            square[1], leader[0], leader[1], terms)


@kernel
def draw_into(g: int, b: int, sf: np.ndarray, kinds: np.ndarray, shapes: np.ndarray, m: int,
              max_obstacles: int, max_tries: int, weights: np.ndarray, tab_f: np.ndarray,
              tab_i: np.ndarray, drawn_f: np.ndarray, drawn_i: np.ndarray, poses: np.ndarray,
              obstacles: np.ndarray, scratch: np.ndarray, pi: np.ndarray) -> int:
    """Draw env ``b``'s task from the bit generator at ``g`` (:func:`~formation_envs.jit.
    bitgen_address` of its generator) by the rules of the module docstring, the generator
    called in the same order and with the same arguments as the Python draw called it, and
    write it: its kernel parameters into the table rows ``tab_f[b]``, ``tab_i[b]``
    (:class:`~formation_envs.sim.TaskTables`; ``weights``: the reward weights every task
    shares), what rebuilds it and where it sits in the rows into ``drawn_f[b]``,
    ``drawn_i[b]`` (``F_*``, ``I_*``), its start poses into ``poses[b] (m, 3)`` and its
    obstacles into ``obstacles[b] (K, 3)`` (zero-padded).

    Args:
        sf: The draw's float parameters (:func:`draw_parameters`, ``S_*``).
        kinds, shapes: Indices into :data:`PATH_KINDS` / codes of
            :func:`~formation_envs.formations.shape_into` to draw from.
        scratch: :func:`draw_workspace_size` floats; ``pi``: one int of scratch.

    Returns:
        The draws rejected before the task (``>= 0``), or the rule that rejected the last of
        ``max_tries`` draws (``*_RULE < 0``; its number in ``drawn_f[b, F_REASON]``).
    """
    (s, cum, kappa_s, buf, pf, path, points, lateral, work, pts, xy, slots, phi, radii, placed,
     tracks, positions, d, w, dl, wl, terms) = _draw_workspace(scratch, m, max_obstacles)
    n_s = s.shape[0]
    lo, hi = sf[S_CURVATURE], sf[S_CURVATURE + 1]
    r_robot, noise, activation = sf[S_ROBOT_RADIUS], sf[S_NOISE], sf[S_ACTIVATION]
    unit = sf[S_UNIT]
    rule, number = 0, 0.0
    for attempt in range(max_tries):
        last = attempt == max_tries - 1
        # -- path
        kind = kinds[integers(g, 0, kinds.shape[0])]
        length = uniform(g, sf[S_LENGTH], sf[S_LENGTH + 1])
        kappa = 0.0 if kind == _STRAIGHT else uniform(g, lo, hi)
        if kind in (_ARC, _LEMNISCATE):
            kappa = max(kappa, min(MIN_ROUND_CURVATURE / unit, hi))
        for k in range(6):
            path[k] = 0.0
        code, n_pf, end, n_way = _draw_path(g, kind, length, kappa, unit, pf, pi, path, points,
                                            lateral, s, cum, kappa_s, positions, buf)
        # -- formation
        shape = integers(g, 0, shapes.shape[0])
        spacing = uniform(g, sf[S_SPACING], sf[S_SPACING + 1])
        jitter = uniform(g, 0.0, sf[S_JITTER])
        shape_into(shapes[shape], m, spacing, pts, work)
        for i in range(m):
            for c in range(2):
                pts[i, c] = pts[i, c] + uniform(g, -1.0, 1.0) * jitter * spacing
        centre(pts, m)
        # -- start poses
        x0, y0, dx0, dy0 = path_at(code, pf, pi, 0.0, buf)[:4]
        heading0 = math.atan2(dy0, dx0)
        turn = heading0 + uniform(g, -0.3, 0.3)
        c, sn = math.cos(turn), math.sin(turn)
        grow = uniform(g, 1.1, 1.3)
        for i in range(m):
            px, py = _rotate(grow * pts[i, 0], grow * pts[i, 1], c, sn)
            xy[i, 0] = px + x0 + uniform(g, -0.1 * unit, 0.1 * unit)
            xy[i, 1] = py + y0 + uniform(g, -0.1 * unit, 0.1 * unit)
            slots[i, 0], slots[i, 1] = _rotate(pts[i, 0], pts[i, 1], c, sn)
        for i in range(m):
            phi[i] = heading0 + uniform(g, -0.4, 0.4)
        # -- obstacles
        n_obs = integers(g, 0, max_obstacles + 1)
        for j in range(n_obs):
            radii[j] = uniform(g, sf[S_RADIUS], sf[S_RADIUS + 1])
        # -- the rules, in order: the path's speed and curvature, the start gaps, the
        # obstacles. Only the last draw's reason is reported, so an earlier draw stops at the
        # first rule it is sure to fail: the gaps first (no path samples needed), the
        # curvature as soon as a sample exceeds the range
        gap = math.inf
        for i in range(m):
            for k in range(i + 1, m):
                ex, ey = xy[i, 0] - xy[k, 0], xy[i, 1] - xy[k, 1]
                gap = min(gap, ex * ex + ey * ey)
        gap = math.sqrt(gap)  # sqrt rounds monotonically: the root of the least square
        crowded = gap < 2.0 * r_robot + 2.0 * noise + 0.1 * unit
        if crowded and not last:
            continue
        measured, slowest, n_done = 0.0, 0.0, 0
        if n_pf:
            measured, slowest, n_done = _geometry(code, pf, pi, end, s, cum, kappa_s,
                                                  positions, buf, LARGEST_CURVATURE,
                                                  math.inf if last else hi)
        if n_pf == 0 or slowest <= MIN_PATH_SPEED:
            rule, number = SPEED_RULE, slowest
            continue
        if n_done < n_s or not (lo <= measured <= hi):
            rule, number = CURVATURE_RULE, measured
            continue
        if crowded:
            rule, number = START_GAP_RULE, gap
            continue
        if not _place_obstacles(g, code, pf, pi, end, s, cum, positions, xy, slots,
                                radii[:n_obs], r_robot, noise, activation, unit, sf[S_BLOCKING],
                                placed, tracks, buf):
            rule, number = OBSTACLE_RULE, 0.0
            continue
        shift_x, shift_y = 0.0, 0.0
        if sf[S_FIT] != 0.0:
            excess, shift_x, shift_y = _arena_fit(positions, slots, xy, placed[:n_obs], r_robot,
                                                  noise, sf[S_ARENA:S_ARENA + 4], sf[S_MARGIN])
            if excess > 0.0:
                rule, number = ARENA_RULE, excess
                continue
            end = _shift_path(kind, path, points, n_way, shift_x, shift_y, pf, pi, end)
            x0, y0 = x0 + shift_x, y0 + shift_y
            for i in range(m):
                xy[i, 0], xy[i, 1] = xy[i, 0] + shift_x, xy[i, 1] + shift_y
            for j in range(n_obs):
                placed[j, 0], placed[j, 1] = placed[j, 0] + shift_x, placed[j, 1] + shift_y
        unit, form_f1, obst_f1, form_i1 = _write_task(n_pf, pf, pi, pts, sf, n_obs, placed,
                                                      weights, tab_f[b], tab_i[b], d, w, dl,
                                                      wl, terms)
        row, irow = drawn_f[b], drawn_i[b]
        row[F_END], row[F_UNIT], row[F_LEADER], row[F_LEADER + 1] = end, unit, x0, y0
        row[F_LENGTH], row[F_CURVATURE], row[F_ARC_LENGTH] = length, measured, cum[n_s - 1]
        row[F_SPACING], row[F_JITTER], row[F_REASON] = spacing, jitter, 0.0
        row[F_SHIFT], row[F_SHIFT + 1] = shift_x, shift_y
        for k in range(6):
            row[F_PATH + k] = path[k]
        for k in range(MAX_WAYPOINTS):
            row[F_WAYPOINTS + 2 * k] = points[k, 0] if k < n_way else 0.0
            row[F_WAYPOINTS + 2 * k + 1] = points[k, 1] if k < n_way else 0.0
        for i in range(m):
            row[F_POINTS + 2 * i], row[F_POINTS + 2 * i + 1] = pts[i, 0], pts[i, 1]
            poses[b, i, 0], poses[b, i, 1], poses[b, i, 2] = xy[i, 0], xy[i, 1], phi[i]
        for j in range(obstacles.shape[1]):
            for k in range(3):
                obstacles[b, j, k] = placed[j, k] if j < n_obs else 0.0
        irow[I_KIND], irow[I_SHAPE], irow[I_REJECTIONS] = kind, shape, attempt
        irow[I_OBSTACLES], irow[I_WAYPOINTS], irow[I_PATH_CODE] = n_obs, n_way, code
        irow[I_PATH_F1], irow[I_FORM_F1], irow[I_OBST_F1], irow[I_FORM_I1] = n_pf, form_f1, \
            obst_f1, form_i1
        return attempt
    drawn_f[b, F_REASON] = number
    return rule


@kernel
def _place_obstacles(g: int, code: int, pf: np.ndarray, pi: np.ndarray, end: float,
                     s: np.ndarray, cum: np.ndarray, positions: np.ndarray, start: np.ndarray,
                     slots: np.ndarray,
                     radii: np.ndarray, r_robot: float, noise: float, activation: float,
                     unit: float, blocking: float, out: np.ndarray, tracks: np.ndarray,
                     buf: np.ndarray) -> bool:
    """Obstacles placed by the rules of the module docstring into ``out (n, 3)``; ``False``
    where one found no place in :data:`OBSTACLE_TRIES` tries.

    Each obstacle is, with probability ``blocking`` (one uniform draw per obstacle, none
    when ``blocking`` is 0, so such draws are unchanged), a *blocking* one: instead of
    keeping off every reference track it must lie across one (some track, for some turn
    of the formation, passes through it), so the robot on it has to leave its reference
    to get round.

    Args:
        s, cum, positions: The path's :func:`_geometry`.
        start: ``(m, 2)`` the robots' start positions [m].
        slots: ``(m, 2)`` the formation's points around the leader, as it starts [m].
        unit: The generator's length unit [m] (its fixed distances are multiples of it).
        tracks: Scratch ``(5 ceil(n / 8) m + 5 m, 2)`` for the reference tracks.
    """
    n_s, m = s.shape[0], slots.shape[0]
    total = cum[n_s - 1]
    ex, ey = path_at(code, pf, pi, end, buf)[:2]
    reach = r_robot + noise + activation
    n_tracks = 0
    radius_f = 0.0
    for i in range(m):
        radius_f = max(radius_f, math.sqrt(slots[i, 0] * slots[i, 0] + slots[i, 1] * slots[i, 1]))
    for j in range(radii.shape[0]):
        r = radii[j]
        width = radius_f + r + activation
        across = blocking > 0.0 and uniform(g, 0.0, 1.0) < blocking
        found = False
        for _ in range(OBSTACLE_TRIES):
            at = _interp(uniform(g, 0.0, max(total - 1.0 * unit, 0.0)), cum, s)
            qx, qy, dqx, dqy = path_at(code, pf, pi, at, buf)[:4]
            h = _py_hypot(dqx, dqy)
            offset = uniform(g, -width, width)
            cx, cy = qx + offset * (-dqy / h), qy + offset * (dqx / h)
            # sqrt rounds correctly and monotonically: the root of the smallest square is the
            # smallest distance, bit for bit
            near = math.inf
            for i in range(m):
                dx, dy = start[i, 0] - cx, start[i, 1] - cy
                near = min(near, dx * dx + dy * dy)
            if math.sqrt(near) - r < reach:
                continue
            dx, dy = ex - cx, ey - cy
            if math.sqrt(dx * dx + dy * dy) - r < radius_f + r_robot + 0.3 * unit:
                continue
            if n_tracks == 0:  # the robots' reference tracks, once needed
                n_tracks = _tracks(positions, slots, tracks[5 * m:], tracks[:5 * m])
            # off every track by the margin, or (across) a track passing through it
            limit = 0.0 if across else r_robot + TRACK_MARGIN * unit
            if _near_track(tracks[5 * m:5 * m + n_tracks], 5 * m, positions, radius_f,
                           at / s[n_s - 1] * (n_s - 1) / 8, cx, cy, r, limit) != across:
                continue
            gap = math.inf
            for k in range(j):
                dx, dy = out[k, 0] - cx, out[k, 1] - cy
                gap = min(gap, (math.sqrt(dx * dx + dy * dy) - out[k, 2]) - r)
            if gap < OBSTACLE_GAP * unit:
                continue
            out[j, 0], out[j, 1], out[j, 2] = cx, cy, r
            found = True
            break
        if not found:
            return False
    return True


@kernel(inline=True)
def _arena_fit(positions: np.ndarray, slots: np.ndarray, start: np.ndarray, obstacles: np.ndarray,
               r_robot: float, noise: float, arena: np.ndarray, margin: float) -> tuple:
    """How a drawn task fits the arena ``(x_min, x_max, y_min, y_max)`` [m] with ``margin``
    [m] to spare: ``(excess, shift x, shift y)``, the largest amount by which its bounding box
    is wider or taller than the room [m] (``<= 0``: it fits) and the shift that centres the
    box in the arena [m]. The box holds the path's points (``positions``) with the formation's
    disc around each (the largest slot distance ``|slots|`` + ``r_robot``: any turn of the
    formation), the starts ``(m, 2)`` with ``r_robot + noise`` around them (``noise``: the
    worst start displacement) and the obstacles ``(n, 3)`` with their radii."""
    reach = 0.0
    for i in range(slots.shape[0]):
        reach = max(reach, math.sqrt(slots[i, 0] * slots[i, 0] + slots[i, 1] * slots[i, 1]))
    reach += r_robot
    lo_x, hi_x, lo_y, hi_y = math.inf, -math.inf, math.inf, -math.inf
    for k in range(positions.shape[0]):
        px, py = positions[k, 0], positions[k, 1]
        lo_x, hi_x = min(lo_x, px - reach), max(hi_x, px + reach)
        lo_y, hi_y = min(lo_y, py - reach), max(hi_y, py + reach)
    body = r_robot + noise
    for i in range(start.shape[0]):
        px, py = start[i, 0], start[i, 1]
        lo_x, hi_x = min(lo_x, px - body), max(hi_x, px + body)
        lo_y, hi_y = min(lo_y, py - body), max(hi_y, py + body)
    for j in range(obstacles.shape[0]):
        px, py, r = obstacles[j, 0], obstacles[j, 1], obstacles[j, 2]
        lo_x, hi_x = min(lo_x, px - r), max(hi_x, px + r)
        lo_y, hi_y = min(lo_y, py - r), max(hi_y, py + r)
    excess = max((hi_x - lo_x) - (arena[1] - arena[0] - 2.0 * margin),
                 (hi_y - lo_y) - (arena[3] - arena[2] - 2.0 * margin))
    return (excess, 0.5 * (arena[0] + arena[1]) - 0.5 * (lo_x + hi_x),
            0.5 * (arena[2] + arena[3]) - 0.5 * (lo_y + hi_y))


@kernel(inline=True)
def _shift_path(kind: int, path: np.ndarray, points: np.ndarray, n_way: int, dx: float,
                dy: float, pf: np.ndarray, pi: np.ndarray, end: float) -> float:
    """The drawn path of ``kind`` (index into :data:`PATH_KINDS`) moved by ``(dx, dy)`` [m]:
    its kernel parameters ``pf`` rebuilt by the functions its class uses (so the table row
    is the class's :attr:`~formation_envs.paths.Path.kernel_args`), its record ``path``
    (:func:`_task_path`) and waypoints moved; returns its end ``L`` (a spline's chords are
    recomputed from the moved points)."""
    if kind == _STRAIGHT:
        placed_params(dx, dy, path[1], pf)
    elif kind == _SINE:
        sine_params(dx, dy, path[3], path[0], path[1], pf)
    elif kind == _ARC:
        path[1], path[2] = path[1] + dx, path[2] + dy
        circle_params(path[1], path[2], path[0], path[3], path[4], path[5] != 0.0, pf)
    elif kind == _LEMNISCATE:
        lemniscate_params(dx, dy, path[2], path[0], path[1], pf)
    else:
        for k in range(n_way):
            points[k, 0], points[k, 1] = points[k, 0] + dx, points[k, 1] + dy
        spline_params(points[:n_way], pf)
        return pf[n_way - 1]
    return end


#: Slack [m] of :func:`_near_track`'s block test (roundings are ~1e-15 m at these sizes).
_SKIP_MARGIN = 1e-6


@kernel(inline=True)
def _near_track(tracks: np.ndarray, block: int, centres: np.ndarray, reach: float,
                first: float, cx: float, cy: float, r: float, limit: float) -> bool:
    """Whether an obstacle of radius ``r`` at ``(cx, cy)`` comes within ``limit`` of the
    ``tracks`` (blocks of ``block`` points, one block per 8th path sample):
    ``sqrt(min |track - c|^2) - r < limit``. The blocks are scanned from ``first`` (where
    the obstacle sits along the path) on, round the end, and the scan stops once the
    closest point so far is close enough: sqrt and the subtraction round monotonically, so
    the answer is the full minimum's, bit for bit.

    Block ``k``'s points lie within ``reach`` of its path point ``centres[k]`` (the
    formation's slots turned about the leader), so a block whose path point is farther
    than ``reach + r + limit`` (and :data:`_SKIP_MARGIN` [m] more, far above the roundings)
    has no point near enough and is skipped: the same answer, without its ``block``
    distances."""
    n_blocks = tracks.shape[0] // block
    start = min(max(int(first + 0.5), 0), n_blocks - 1)
    far = reach + r + limit + _SKIP_MARGIN
    near = math.inf
    for t in range(n_blocks):
        b = start + t if start + t < n_blocks else start + t - n_blocks
        px, py = centres[b, 0] - cx, centres[b, 1] - cy
        if px * px + py * py > far * far:
            continue
        # four running minima (the minimum of a set does not depend on the order)
        n0, n1, n2, n3 = near, near, near, near
        k, stop = b * block, (b + 1) * block
        while k + 4 <= stop:
            ax, ay = tracks[k, 0] - cx, tracks[k, 1] - cy
            bx, by = tracks[k + 1, 0] - cx, tracks[k + 1, 1] - cy
            qx, qy = tracks[k + 2, 0] - cx, tracks[k + 2, 1] - cy
            ex, ey = tracks[k + 3, 0] - cx, tracks[k + 3, 1] - cy
            n0, n1 = min(n0, ax * ax + ay * ay), min(n1, bx * bx + by * by)
            n2, n3 = min(n2, qx * qx + qy * qy), min(n3, ex * ex + ey * ey)
            k += 4
        while k < stop:
            ax, ay = tracks[k, 0] - cx, tracks[k, 1] - cy
            n0 = min(n0, ax * ax + ay * ay)
            k += 1
        near = min(min(n0, n1), min(n2, n3))
        if math.sqrt(near) - r < limit:
            return True
    return False


@kernel(inline=True)
def _tracks(positions: np.ndarray, slots: np.ndarray, out: np.ndarray,
            turned: np.ndarray) -> int:
    """The robots' reference tracks into ``out``: the path at every 8th sample
    (``positions``) shifted by each slot ``(m, 2)`` [m], the formation turned by 5 angles
    from ``-TRACK_TURN`` to ``TRACK_TURN`` (its final orientation depends on the start
    noise; ``turned``: scratch ``(5 m, 2)``). Returns the count."""
    m = slots.shape[0]
    step = (TRACK_TURN - -TRACK_TURN) / 4  # numpy.linspace(-TRACK_TURN, TRACK_TURN, 5)
    for t in range(5):
        a = t * step + -TRACK_TURN if t < 4 else TRACK_TURN
        ca, sa = math.cos(a), math.sin(a)
        for i in range(m):
            # slots @ [[cos a, sin a], [-sin a, cos a]] as numpy's @ rounds it
            turned[t * m + i, 0] = fma(slots[i, 1], -sa, slots[i, 0] * ca + 0.0)
            turned[t * m + i, 1] = fma(slots[i, 1], ca, slots[i, 0] * sa + 0.0)
    n = 0
    for k in range(positions.shape[0]):
        px, py = positions[k, 0], positions[k, 1]
        for j in range(5 * m):
            out[n, 0], out[n, 1] = px + turned[j, 0], py + turned[j, 1]
            n += 1
    return n


@kernel(inline=True)
def _write_task(n_pf: int, pf: np.ndarray, pi: np.ndarray, pts: np.ndarray, sf: np.ndarray,
                n_obs: int, placed: np.ndarray, weights: np.ndarray, row: np.ndarray,
                irow: np.ndarray, d: np.ndarray, w: np.ndarray, dl: np.ndarray, wl: np.ndarray,
                terms: np.ndarray) -> tuple:
    """A task's rows of the kernels' tables (:func:`~formation_envs.sim.pack`'s layout:
    path, formation, obstacles, reward weights; zero-padded): the drawn path ``pf``, ``pi``,
    the rigid formation of ``pts`` with
    :func:`~formation_envs.formations.rigid_with_stiffness`'s weights, the placed obstacles
    (``d``, ``w``: scratch ``(m, m)``; ``dl``, ``wl``: ``(m,)``; ``terms``: one per edge).
    Returns ``(the formation's error unit, the ends of the formation's and the obstacles'
    floats, the end of the formation's ints)``."""
    m = pts.shape[0]
    for k in range(n_pf):
        row[k] = pf[k]
    irow[0] = pi[0]
    # the formation: rigid_with_stiffness(pts) = from_points(pts, k, LEADER_RATIO k)
    weight = rigid_weight(pts, sf[S_STIFFNESS], sf[S_LEADER_RATIO])
    for i in range(m):
        for j in range(m):
            w[i, j] = weight if i != j else 0.0
        wl[i] = sf[S_LEADER_RATIO] * weight
    point_distances(pts, d, dl)
    n_e = pack_rigid(d, w, dl, wl, row[n_pf:], irow[1:])
    unit = max(rigid_error_unit(row[n_pf:], n_e, sf[S_FORMATION_SCALE], terms), 1e-12)
    o = n_pf + 2 * n_e
    for j in range(n_obs):
        row[o + 3 * j], row[o + 3 * j + 1], row[o + 3 * j + 2] = placed[j, 0], placed[j, 1], \
            placed[j, 2]
    o += 3 * n_obs
    for k in range(weights.shape[0]):
        row[o + k] = weights[k]
    for k in range(o + weights.shape[0], row.shape[0]):
        row[k] = 0.0
    for k in range(2 + 2 * n_e, irow.shape[0]):
        irow[k] = 0
    return unit, n_pf + 2 * n_e, o, 2 + 2 * n_e


@kernel
def draw_serial(addresses: np.ndarray, idx: np.ndarray, sf: np.ndarray, kinds: np.ndarray,
                shapes: np.ndarray, m: int, max_obstacles: int, max_tries: int,
                weights: np.ndarray, tab_f: np.ndarray, tab_i: np.ndarray, drawn_f: np.ndarray,
                drawn_i: np.ndarray, poses: np.ndarray, obstacles: np.ndarray,
                results: np.ndarray, chunks: int, scratch: np.ndarray,
                scratch_i: np.ndarray) -> None:
    """:func:`draw_into` for the envs ``idx`` in turn (env ``idx[r]`` from the bit generator
    at ``addresses[r]``, its result into ``results[r]``); ``chunks`` is ignored."""
    for r in range(idx.shape[0]):
        results[r] = draw_into(addresses[r], idx[r], sf, kinds, shapes, m, max_obstacles,
                               max_tries, weights, tab_f, tab_i, drawn_f, drawn_i, poses,
                               obstacles, scratch[0], scratch_i[0])


@kernel(parallel=True)
def draw_parallel(addresses: np.ndarray, idx: np.ndarray, sf: np.ndarray, kinds: np.ndarray,
                  shapes: np.ndarray, m: int, max_obstacles: int, max_tries: int,
                  weights: np.ndarray, tab_f: np.ndarray, tab_i: np.ndarray,
                  drawn_f: np.ndarray, drawn_i: np.ndarray, poses: np.ndarray,
                  obstacles: np.ndarray, results: np.ndarray, chunks: int,
                  scratch: np.ndarray, scratch_i: np.ndarray) -> None:
    """:func:`draw_serial` with the envs split into ``chunks`` over numba's threads (every
    env's generator its own: each generator's stream is the same as in turn)."""
    n = idx.shape[0]
    for c in numba.prange(chunks):
        for r in range(c * n // chunks, (c + 1) * n // chunks):
            results[r] = draw_into(addresses[r], idx[r], sf, kinds, shapes, m, max_obstacles,
                                   max_tries, weights, tab_f, tab_i, drawn_f, drawn_i, poses,
                                   obstacles, scratch[c], scratch_i[c])


def resolve_lapack() -> None:
    """Call the LAPACK routines the draw uses (``dgesv``, ``dsyevd``) once from this thread.

    numba looks each routine up under the GIL on its first call; in a worker thread of
    :func:`draw_parallel` that call would wait for the GIL its caller holds. Call this
    before the first parallel draw of a process (cheap afterwards)."""
    spline_params(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]]), np.empty(19))
    rigid_weight(fm.regular_polygon(3), TARGET_STIFFNESS, LEADER_RATIO)


def draw_parameters(template: ScenarioConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`draw_into` draws from for ``template``: ``(float parameters (S_*),
    path kinds (indices into PATH_KINDS), shape codes)``."""
    spec: ProceduralSpec = template.procedural
    ranges = spec.ranges(template.split)
    kinds = [PATH_KINDS.index(k) for k in spec.path_kinds
             if k != "straight" or ranges.curvature[0] == 0.0]
    sf = np.zeros(SPEC_FLOATS)
    sf[S_LENGTH:S_LENGTH + 2] = spec.path_length
    sf[S_CURVATURE:S_CURVATURE + 2] = ranges.curvature
    sf[S_SPACING:S_SPACING + 2] = ranges.spacing
    sf[S_RADIUS:S_RADIUS + 2] = ranges.obstacle_radius
    sf[S_JITTER], sf[S_ROBOT_RADIUS] = spec.jitter, template.robot_radius
    sf[S_NOISE] = math.sqrt(2.0) * template.init_position_noise
    sf[S_ACTIVATION] = template.obstacle_activation
    sf[S_STIFFNESS], sf[S_LEADER_RATIO] = TARGET_STIFFNESS, LEADER_RATIO
    sf[S_FORMATION_SCALE] = template.rewards.formation_scale
    sf[S_UNIT], sf[S_BLOCKING] = spec.unit, spec.blocking_obstacles
    if template.arena is not None:
        sf[S_FIT], sf[S_MARGIN] = 1.0, spec.arena_margin
        sf[S_ARENA:S_ARENA + 4] = template.arena
    return (sf, np.array(kinds, dtype=np.int64),
            np.array([fm.SHAPE_CODES[s] for s in spec.shapes], dtype=np.int64))


class TaskRejectedError(ValueError):
    """No procedural draw passed the rejection rules within ``procedural.max_tries``: the
    config is valid, but its ranges leave (almost) no task that can be built."""


def rejection_error(template: ScenarioConfig, rule: int, number: float) -> TaskRejectedError:
    """The error of a reset whose ``spec.max_tries`` draws were all rejected, the last by
    ``rule`` (a ``*_RULE`` of :func:`draw_into`, ``number`` its measure)."""
    spec: ProceduralSpec = template.procedural
    ranges = spec.ranges(template.split)
    noise = math.sqrt(2.0) * template.init_position_noise
    reason = {
        CURVATURE_RULE: f"path curvature {number:.3g} outside {ranges.curvature}",
        START_GAP_RULE: f"robots start {number:.3g} m apart (< "
                        f"{2.0 * template.robot_radius + 2.0 * noise + 0.1 * spec.unit:.3g} m)",
        OBSTACLE_RULE: "no room for the obstacles",
        SPEED_RULE: f"path: a waypoint spline's speed {number:.3g} <= {MIN_PATH_SPEED:g}",
        ARENA_RULE: f"the task is {number:.3g} m too wide or tall for the arena "
                    f"{template.arena} less procedural.arena_margin = {spec.arena_margin:g} m",
    }[rule]
    return TaskRejectedError(
        f"procedural: no task passed the rejection rules in {spec.max_tries} draws (last: "
        f"{reason}); widen the ranges of procedural.{template.split}, lower "
        "procedural.max_obstacles or raise procedural.max_tries")


def _task_path(drawn_f: np.ndarray, drawn_i: np.ndarray) -> paths.Path:
    """The drawn path, built by its class from the draw's record."""
    kind, p = PATH_KINDS[int(drawn_i[I_KIND])], [float(v) for v in drawn_f[F_PATH:F_PATH + 6]]
    start = (float(drawn_f[F_SHIFT]), float(drawn_f[F_SHIFT + 1]))
    if kind == "straight":
        return paths.StraightPath(length=p[0], heading=p[1], start=start)
    if kind == "sine":
        return paths.SinePath(amplitude=p[0], wavelength=p[1], length=p[2], heading=p[3],
                              start=start)
    if kind == "arc":
        return paths.CirclePath(radius=p[0], center=(p[1], p[2]), laps=p[3], start_angle=p[4],
                                clockwise=bool(p[5]))
    if kind == "lemniscate":
        return paths.LemniscatePath(size=p[0], laps=p[1], heading=p[2], start=start)
    n = int(drawn_i[I_WAYPOINTS])
    points = drawn_f[F_WAYPOINTS:F_WAYPOINTS + 2 * n].reshape(n, 2)
    return paths.WaypointPath(waypoints=val.as_tuple(points))


def task_config(template: ScenarioConfig, drawn_f: np.ndarray, drawn_i: np.ndarray,
                poses: np.ndarray, obstacles: np.ndarray) -> ScenarioConfig:
    """The drawn task as an ordinary validated config (``procedural = None``), built through
    the public classes from one env's draw record (:func:`draw_into`'s ``drawn_f[b]``,
    ``drawn_i[b]``, ``poses[b]``, ``obstacles[b]``)."""
    m = template.m
    n_obs = int(drawn_i[I_OBSTACLES])
    points = drawn_f[F_POINTS:F_POINTS + 2 * m].reshape(m, 2)
    return dataclasses.replace(
        template, formation=fm.rigid_with_stiffness(points, TARGET_STIFFNESS, LEADER_RATIO),
        path=_task_path(drawn_f, drawn_i), initial_poses=val.as_tuple(poses),
        obstacles=val.as_tuple(obstacles[:n_obs]) if n_obs else (), procedural=None)


def task_params(template: ScenarioConfig, drawn_f: np.ndarray, drawn_i: np.ndarray,
                obstacles: np.ndarray) -> TaskParams:
    """The drawn parameters of one env's draw record (see :func:`task_config`)."""
    n_obs = int(drawn_i[I_OBSTACLES])
    return TaskParams(template.split, PATH_KINDS[int(drawn_i[I_KIND])],
                      float(drawn_f[F_ARC_LENGTH]), float(drawn_f[F_CURVATURE]),
                      template.procedural.shapes[int(drawn_i[I_SHAPE])],
                      float(drawn_f[F_SPACING]), float(drawn_f[F_JITTER]),
                      tuple(float(r) for r in obstacles[:n_obs, 2]),
                      int(drawn_i[I_REJECTIONS]))


def path_geometry(path: paths.Path, n: int = PATH_SAMPLES) -> tuple[np.ndarray, np.ndarray,
                                                                      np.ndarray]:
    r"""``(s, cumulative length [m], curvature [1/m])`` on ``n`` samples of ``[0, L]``;
    curvature :math:`\kappa = |p' \times p''| / \lVert p'\rVert^3` (the draw's compiled
    :func:`_geometry`)."""
    kind, pf, pi = path.kernel_args
    s, cum, kappa = np.empty(n), np.empty(n), np.empty(n)
    _geometry(kind, pf, pi, float(path.length), s, cum, kappa, np.empty(((n + 7) // 8, 2)),
              np.empty(6), EVERY_CURVATURE, math.inf)
    raise_callback_error()
    return s, cum, kappa


def max_curvature(path: paths.Path) -> float:
    """The path's largest curvature on a dense sample [1/m]."""
    return float(path_geometry(path)[2].max())


def draw_task(template: ScenarioConfig, rng: np.random.Generator) -> tuple[ScenarioConfig,
                                                                          TaskParams]:
    """Draw one task of ``template``'s procedural spec and split from ``rng``
    (:func:`draw_into`; what a reset of a procedural simulator draws).

    Returns:
        The task (an ordinary config: ``procedural = None``) and its drawn parameters.

    Raises:
        ValueError: no draw passed the rejection rules in ``spec.max_tries`` tries.
    """
    spec: ProceduralSpec = template.procedural
    m, k = spec.m, spec.max_obstacles
    weights = packed_weights(template.rewards)
    width_f, width_i = table_widths(m, k, weights.size)
    tab_f, tab_i = np.zeros((1, width_f)), np.zeros((1, width_i), dtype=np.int64)
    drawn_f, drawn_i = np.zeros((1, F_POINTS + 2 * m)), np.zeros((1, DRAWN_INTS), dtype=np.int64)
    poses, obstacles = np.zeros((1, m, 3)), np.zeros((1, k, 3))
    sf, kinds, shapes = draw_parameters(template)
    result = draw_into(bitgen_address(rng), 0, sf, kinds, shapes, m, k, spec.max_tries, weights,
                       tab_f, tab_i, drawn_f, drawn_i, poses, obstacles,
                       np.zeros(draw_workspace_size(m, k)), np.zeros(1, dtype=np.int64))
    if result < 0:
        raise rejection_error(template, result, float(drawn_f[0, F_REASON]))
    return (task_config(template, drawn_f[0], drawn_i[0], poses[0], obstacles[0]),
            task_params(template, drawn_f[0], drawn_i[0], obstacles[0]))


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


#: Episode length of the ``procedural`` scenario [steps].
MAX_CYCLES = 1200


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
        max_cycles=MAX_CYCLES,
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
    "MAX_CYCLES",
    "PATH_KINDS",
    "RANGE_LIMITS",
    "SHAPE_KINDS",
    "ProceduralSpec",
    "SplitRanges",
    "TaskParams",
    "TaskRejectedError",
    "check_template",
    "draw_into",
    "draw_parallel",
    "draw_serial",
    "draw_task",
    "max_curvature",
    "path_geometry",
    "procedural_config",
    "task_config",
    "task_params",
    "template_config",
]
