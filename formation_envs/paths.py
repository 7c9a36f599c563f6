r"""Leader paths :math:`p_0(s)` with analytic first and second derivatives.

A path maps its parameter :math:`s \in [0, L]` (``length``) to a point in the
plane [m]. The virtual leader moves along it with (paper, Section II)

.. math::

    \dot s_0 = \frac{c_0\, e^{-\alpha_0 \rho_0}}{\lVert p_0'(s_0) \rVert},

so its speed along the path is :math:`c_0 e^{-\alpha_0\rho_0}` [m/s] whatever the
parametrisation; a path only has to be smooth with :math:`p_0'(s) \ne 0`.

Every path is a frozen dataclass (hashable, picklable, overridable field by
field) with one method, :meth:`Path.evaluate`, over a batch of parameters ``s``
of shape ``(B,)``. The evaluation itself is one compiled kernel,
:func:`path_at` (a scalar ``s`` in, the point and its two derivatives out),
which the simulator's kernels call directly: each built-in path describes itself
to it by a kind number and a packed parameter array (:attr:`Path.kernel_args`).

User paths (:class:`CallablePath`) come in two speeds: numba-compiled scalar
functions are called from the kernels through a C function pointer (full
speed), plain Python vectorised functions through a ``ctypes`` callback (a few
µs per evaluation, five per env and step).
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numba.extending import is_jitted

from . import validation as val
from .jit import (
    PATH_PROTOTYPE,
    PATH_SIGNATURE,
    as_array,
    call_path,
    kernel,
    python_callback,
    record_callback_error,
)

#: Smallest admissible path speed ``||p0'(s)||``; below it the leader's speed law is singular.
MIN_PATH_SPEED = 1e-9

# Kinds of :func:`path_at` (``Path.kernel_args[0]``).
STRAIGHT, SINE, CIRCLE, LEMNISCATE, WAYPOINTS, NUMBA_CALLABLE, PYTHON_CALLABLE = range(7)


@kernel(inline=True)
def _placed(c: float, sn: float, x0: float, y0: float, px: float, py: float, dpx: float,
            dpy: float, ddpx: float, ddpy: float) -> tuple:
    """A path given in its own frame rotated by ``(cos, sin) = (c, sn)`` and moved to ``(x0, y0)``."""
    return (x0 + c * px - sn * py, y0 + sn * px + c * py,
            c * dpx - sn * dpy, sn * dpx + c * dpy,
            c * ddpx - sn * ddpy, sn * ddpx + c * ddpy)


@kernel(inline=True)
def spline_segment_at(pf: np.ndarray, n: int, seg: int, s: float) -> tuple:
    """A ``WAYPOINTS`` path of ``n`` knots (``pf``: :func:`spline_params`) at ``s`` on its
    segment ``seg`` (the last knot ``<= s``, clamped to ``[0, n - 2]``), as :func:`path_at`:
    ``p = c0 + c1 u + c2 u^2 + c3 u^3`` with ``u = s - knot_seg``, and its two derivatives."""
    u = s - pf[seg]
    o = n + 8 * seg  # c0x c0y c1x c1y c2x c2y c3x c3y of the segment
    return (pf[o] + u * (pf[o + 2] + u * (pf[o + 4] + u * pf[o + 6])),
            pf[o + 1] + u * (pf[o + 3] + u * (pf[o + 5] + u * pf[o + 7])),
            pf[o + 2] + u * (2.0 * pf[o + 4] + 3.0 * u * pf[o + 6]),
            pf[o + 3] + u * (2.0 * pf[o + 5] + 3.0 * u * pf[o + 7]),
            2.0 * pf[o + 4] + 6.0 * u * pf[o + 6],
            2.0 * pf[o + 5] + 6.0 * u * pf[o + 7])


@kernel(inline=True)
def path_at(kind: int, pf: np.ndarray, pi: np.ndarray, s: float, buf: np.ndarray) -> tuple:
    r""":math:`p_0(s)`, :math:`p_0'(s)`, :math:`p_0''(s)` as ``(x, y, x', y', x'', y'')``.

    Args:
        kind: The path's kind (module constants ``STRAIGHT`` ...).
        pf: Its float parameters (:attr:`Path.kernel_args`).
        pi: Its integer parameters (user paths: the callback's address).
        s: Path parameter.
        buf: Scratch ``(6,)`` (the callback of a user path writes there).
    """
    if kind == STRAIGHT:  # pf = (x0, y0, cos, sin)
        c, sn = pf[2], pf[3]
        return pf[0] + c * s, pf[1] + sn * s, c, sn, 0.0, 0.0
    if kind == SINE:  # (x0, y0, cos, sin, A, k): (s, A sin ks) placed
        a, k = pf[4], pf[5]
        sin, cos = math.sin(k * s), math.cos(k * s)
        return _placed(pf[2], pf[3], pf[0], pf[1],
                       s, a * sin, 1.0, a * k * cos, 0.0, -a * k * k * sin)
    if kind == CIRCLE:  # (cx, cy, R, w = ±1/R, theta0): c + R (cos, sin)(theta0 + w s)
        r, w = pf[2], pf[3]
        theta = pf[4] + w * s
        c, sn = math.cos(theta), math.sin(theta)
        return (pf[0] + r * c, pf[1] + r * sn, -r * w * sn, r * w * c,
                -r * w * w * c, -r * w * w * sn)
    if kind == LEMNISCATE:  # (x0, y0, cos, sin, a): a (sin s, sin s cos s) placed
        a = pf[4]
        sin, cos = math.sin(s), math.cos(s)
        return _placed(pf[2], pf[3], pf[0], pf[1], a * sin, a * (sin * cos), a * cos,
                       a * (cos * cos - sin * sin), -a * sin, -4.0 * a * (sin * cos))
    if kind == WAYPOINTS:  # pi = (n,), pf = knots (n), coefficients (n - 1, 4, 2)
        n = pi[0]
        seg = 0  # the last knot <= s (binary search), clamped to a segment
        hi = n - 1
        while hi - seg > 1:
            mid = (seg + hi) // 2
            if pf[mid] <= s:
                seg = mid
            else:
                hi = mid
        return spline_segment_at(pf, n, seg, s)
    call_path(pi[0], s, buf)  # NUMBA_CALLABLE or PYTHON_CALLABLE: a C callback
    return buf[0], buf[1], buf[2], buf[3], buf[4], buf[5]


@kernel
def _evaluate(kind: int, pf: np.ndarray, pi: np.ndarray, s: np.ndarray, out: np.ndarray,
              buf: np.ndarray) -> None:
    """:func:`path_at` at every ``s[b]`` into ``out (3, B, 2)`` (value, first, second derivative)."""
    for b in range(s.shape[0]):
        px, py, dpx, dpy, ddpx, ddpy = path_at(kind, pf, pi, s[b], buf)
        out[0, b, 0], out[0, b, 1] = px, py
        out[1, b, 0], out[1, b, 1] = dpx, dpy
        out[2, b, 0], out[2, b, 1] = ddpx, ddpy




@kernel(inline=True)
def placed_params(x0: float, y0: float, heading: float, pf: np.ndarray) -> None:
    """``pf[:4] = (x0, y0, cos heading, sin heading)``: the placement of ``STRAIGHT``,
    ``SINE`` and ``LEMNISCATE`` paths (start [m], heading [rad])."""
    pf[0], pf[1], pf[2], pf[3] = x0, y0, math.cos(heading), math.sin(heading)


@kernel(inline=True)
def sine_params(x0: float, y0: float, heading: float, amplitude: float, wavelength: float,
                pf: np.ndarray) -> None:
    """A ``SINE`` path's parameters into ``pf (6,)``: placement, ``A`` [m], ``k = 2 pi / lambda``
    [1/m]."""
    placed_params(x0, y0, heading, pf)
    pf[4], pf[5] = amplitude, 2.0 * math.pi / wavelength


@kernel(inline=True)
def circle_params(cx: float, cy: float, radius: float, laps: float, start_angle: float,
                  clockwise: bool, pf: np.ndarray) -> float:
    """A ``CIRCLE`` path's parameters into ``pf (5,)`` (centre [m], ``R`` [m], ``w = ±1/R``
    [rad/m], start angle [rad]); returns its length ``2 pi R laps`` [m]."""
    pf[0], pf[1], pf[2] = cx, cy, radius
    pf[3], pf[4] = (-1.0 if clockwise else 1.0) / radius, start_angle
    return 2.0 * math.pi * radius * laps


@kernel(inline=True)
def lemniscate_params(x0: float, y0: float, heading: float, size: float, laps: float,
                      pf: np.ndarray) -> float:
    """A ``LEMNISCATE`` path's parameters into ``pf (5,)`` (placement, size ``a`` [m]);
    returns its length ``2 pi laps`` (the parameter is an angle)."""
    placed_params(x0, y0, heading, pf)
    pf[4] = size
    return 2.0 * math.pi * laps


@kernel(nrt=True)
def spline_params(points: np.ndarray, pf: np.ndarray) -> int:
    """The natural cubic spline through ``points (n, 2)`` (:class:`WaypointPath`) into ``pf``
    (``WAYPOINTS`` parameters: the ``n`` knots, cumulative chord lengths [m], then per segment
    ``c0x c0y c1x c1y c2x c2y c3x c3y``, ``p = c0 + c1 u + c2 u^2 + c3 u^3``). The second
    derivatives at the inner knots solve the spline's tridiagonal system through LAPACK's
    ``dgesv`` (numba's ``np.linalg.solve``: the routine numpy calls, so the same bits).

    Returns:
        ``-1``, or the first ``k`` whose points ``k`` and ``k + 1`` coincide (a chord of at
        most 1e-9 m; nothing else is written).
    """
    n = points.shape[0]
    o = n  # the coefficients' offset
    pf[0] = 0.0
    for i in range(n - 1):
        dx, dy = points[i + 1, 0] - points[i, 0], points[i + 1, 1] - points[i, 1]
        chord = math.sqrt(dx * dx + dy * dy)
        if chord <= 1e-9:
            return i
        pf[i + 1] = pf[i] + chord
        pf[o + 8 * i] = chord  # the chord, until the coefficients replace it
    mom = np.zeros((n, 2))  # second derivatives, 0 at both ends
    if n > 2:
        a, rhs = np.zeros((n - 2, n - 2)), np.zeros((n - 2, 2))
        for i in range(1, n - 1):
            r = i - 1
            h0, h1 = pf[o + 8 * (i - 1)], pf[o + 8 * i]
            a[r, r] = (h0 + h1) / 3.0
            if r > 0:
                a[r, r - 1] = h0 / 6.0
            if r < n - 3:
                a[r, r + 1] = h1 / 6.0
            for c in range(2):
                rhs[r, c] = ((points[i + 1, c] - points[i, c]) / h1
                             - (points[i, c] - points[i - 1, c]) / h0)
        inner = np.linalg.solve(a, rhs)
        for r in range(n - 2):
            mom[r + 1, 0], mom[r + 1, 1] = inner[r, 0], inner[r, 1]
    for i in range(n - 1):
        h = pf[o + 8 * i]
        for c in range(2):
            pf[o + 8 * i + c] = points[i, c]
            pf[o + 8 * i + 2 + c] = ((points[i + 1, c] - points[i, c]) / h
                                     - h * (2.0 * mom[i, c] + mom[i + 1, c]) / 6.0)
            pf[o + 8 * i + 4 + c] = mom[i, c] / 2.0
            pf[o + 8 * i + 6 + c] = (mom[i + 1, c] - mom[i, c]) / (6.0 * h)
    return -1


class Path(ABC):
    """Base class of leader paths; subclasses are frozen dataclasses.

    Attributes:
        length: Parameter value ``L`` at which the path ends (the episode's goal).
    """

    length: float

    @property
    @abstractmethod
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        """``(kind, float parameters, int parameters)`` describing the path to :func:`path_at`."""

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        """Position and derivatives at parameters ``s`` ``(B,)`` (computed by :func:`path_at`).

        Args:
            s: Path parameters, shape ``(B,)`` (float64 or float32; the result has its dtype).
            order: Highest derivative returned (0, 1 or 2).

        Returns:
            ``order + 1`` arrays of shape ``(B, 2)``: :math:`p_0` [m],
            :math:`dp_0/ds` and :math:`d^2p_0/ds^2`.
        """
        s = np.ascontiguousarray(val.as_float(s))
        out = np.empty((3, s.shape[0], 2), dtype=s.dtype)
        kind, pf, pi = self.kernel_args
        _evaluate(kind, pf, pi, s, out, np.empty(6))
        return tuple(out[: order + 1])

    def sample(self, n: int = 256) -> np.ndarray:
        """``(n, 2)`` points along the path from ``s = 0`` to ``s = length``."""
        return self.evaluate(np.linspace(0.0, self.length, n), order=0)[0]

    def _check_regular(self) -> None:
        """Refuse paths whose speed vanishes somewhere on a dense sample."""
        s = np.linspace(0.0, self.length, 2049)
        p, dp, ddp = self.evaluate(s, order=2)
        name = type(self).__name__
        for label, arr in (("position", p), ("first derivative", dp), ("second derivative", ddp)):
            if arr.shape != (s.size, 2) or not np.all(np.isfinite(arr)):
                raise ValueError(f"path: {name} {label} must be finite with shape (B, 2)")
        speed = np.linalg.norm(dp, axis=1)
        if speed.min() <= MIN_PATH_SPEED:
            at = float(s[int(np.argmin(speed))])
            raise ValueError(
                f"path: {name} has ||dp0/ds|| = {speed.min():.3g} <= {MIN_PATH_SPEED:g} "
                f"near s = {at:.4g}; the leader's speed law needs a regular path"
            )


class _PlacedPath(Path):
    """A path given in its own frame, then rotated by ``heading`` and moved to ``start``."""

    start: tuple[float, float]
    heading: float

    def _validate_placement(self) -> None:
        object.__setattr__(self, "start", val.as_tuple(val.array("path.start", self.start, (2,))))
        object.__setattr__(self, "heading", val.real("path.heading", self.heading))


@dataclass(frozen=True)
class StraightPath(_PlacedPath):
    """A straight segment parametrised by arc length.

    Args:
        length: Segment length [m].
        start: Starting point [m].
        heading: Direction of travel [rad].
    """

    length: float = 5.0
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", val.positive("path.length", self.length))
        self._validate_placement()

    @functools.cached_property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        pf = np.empty(4)
        placed_params(*self.start, self.heading, pf)
        return STRAIGHT, pf, np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class SinePath(_PlacedPath):
    r"""A sinusoid :math:`p_0(s) = (s,\; A \sin(2\pi s/\lambda))`, then placed.

    Args:
        amplitude: :math:`A` [m] (0 gives a straight line).
        wavelength: :math:`\lambda` [m].
        length: End of the path, measured along the sinusoid's axis [m].
        start: Point at ``s = 0`` [m].
        heading: Direction of the sinusoid's axis [rad].
    """

    amplitude: float = 0.5
    wavelength: float = 4.0
    length: float = 4.0
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", val.real("path.amplitude", self.amplitude))
        object.__setattr__(self, "wavelength", val.positive("path.wavelength", self.wavelength))
        object.__setattr__(self, "length", val.positive("path.length", self.length))
        self._validate_placement()

    @functools.cached_property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        pf = np.empty(6)
        sine_params(*self.start, self.heading, self.amplitude, self.wavelength, pf)
        return SINE, pf, np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class CirclePath(Path):
    r"""A circle traversed counter-clockwise (or clockwise), parametrised by arc length.

    :math:`p_0(s) = c + R(\cos\theta, \sin\theta)` with
    :math:`\theta = \theta_0 \pm s/R`.

    Args:
        radius: :math:`R` [m].
        center: :math:`c` [m].
        laps: Number of laps; ``length = laps * 2*pi*R``.
        start_angle: :math:`\theta_0` [rad].
        clockwise: Direction of travel.
    """

    radius: float = 2.0
    center: tuple[float, float] = (0.0, 0.0)
    laps: float = 1.0
    start_angle: float = -math.pi / 2
    clockwise: bool = False
    length: float = field(init=False)
    _params: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", val.positive("path.radius", self.radius))
        object.__setattr__(self, "center", val.as_tuple(val.array("path.center", self.center, (2,))))
        object.__setattr__(self, "laps", val.positive("path.laps", self.laps))
        object.__setattr__(self, "start_angle", val.real("path.start_angle", self.start_angle))
        object.__setattr__(self, "clockwise", val.boolean("path.clockwise", self.clockwise))
        pf = np.empty(5)
        length = circle_params(*self.center, self.radius, self.laps, self.start_angle,
                               self.clockwise, pf)
        object.__setattr__(self, "length", float(length))
        object.__setattr__(self, "_params", pf)

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        return CIRCLE, self._params, np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class LemniscatePath(_PlacedPath):
    r"""Figure-eight (lemniscate of Gerono) :math:`p_0(s) = a(\sin s,\; \sin s \cos s)`.

    The parameter is an angle [rad]; :math:`\lVert p_0'\rVert \ge a/\sqrt{2} > 0`.
    The curve starts at its crossing point, heading along +x (before placement).

    Args:
        size: :math:`a`, half the width of the eight [m].
        laps: Number of loops of the eight; ``length = 2*pi*laps``.
        start: Crossing point [m].
        heading: Rotation of the eight [rad].
    """

    size: float = 2.0
    laps: float = 1.0
    start: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    length: float = field(init=False)
    _params: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", val.positive("path.size", self.size))
        object.__setattr__(self, "laps", val.positive("path.laps", self.laps))
        self._validate_placement()
        pf = np.empty(5)
        length = lemniscate_params(*self.start, self.heading, self.size, self.laps, pf)
        object.__setattr__(self, "length", float(length))
        object.__setattr__(self, "_params", pf)

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        return LEMNISCATE, self._params, np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class WaypointPath(Path):
    """A natural cubic spline through waypoints, parametrised by cumulative chord length.

    The spline is C² (continuous curvature), passes through every waypoint, and
    is extrapolated by its end polynomials outside ``[0, length]``.

    Args:
        waypoints: ``(n, 2)`` points [m], ``n >= 2``, consecutive points distinct.
    """

    waypoints: tuple[tuple[float, float], ...] = ((0.0, 0.0), (2.0, 1.0), (4.0, 0.0))
    length: float = field(init=False)
    _params: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = val.array("path.waypoints", self.waypoints, (None, 2))
        if pts.shape[0] < 2:
            raise ValueError(f"path.waypoints: need at least 2 points, got {pts.shape[0]}")
        n = pts.shape[0]
        params = np.empty(n + 8 * (n - 1))
        k = spline_params(np.ascontiguousarray(pts), params)
        if k >= 0:
            raise ValueError(f"path.waypoints: points {k} and {k + 1} coincide")
        object.__setattr__(self, "waypoints", val.as_tuple(pts))
        object.__setattr__(self, "_params", params)
        object.__setattr__(self, "length", float(params[n - 1]))
        self._check_regular()

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        n = len(self.waypoints)
        return WAYPOINTS, self._params, np.array([n], dtype=np.int64)


PathFunction = Callable[[np.ndarray], np.ndarray]

def _compile_path(position: Callable, velocity: Callable, acceleration: Callable) -> Any:
    """The C callback (:data:`~formation_envs.jit.PATH_SIGNATURE`) of three numba-compiled
    scalar functions ``s -> (x, y)``."""

    @numba.cfunc(PATH_SIGNATURE)
    def path_callback(s, out_ptr):  # pragma: no cover - compiled
        out = numba.carray(out_ptr, 6)
        out[0], out[1] = position(s)
        out[2], out[3] = velocity(s)
        out[4], out[5] = acceleration(s)

    return path_callback


@dataclass(frozen=True)
class CallablePath(Path):
    """A user-supplied path from three callables: position, velocity, acceleration.

    Two kinds of callables are accepted (all three of one kind):

    * **numba-compiled** (``@numba.njit``) *scalar* functions ``s -> (x, y)``: the
      simulator's kernels call them through a C callback at full speed (they are
      compiled into the callback once per process, about 0.2 s);
    * **plain Python** *vectorised* functions mapping parameters ``s`` of shape
      ``(B,)`` to an array ``(B, 2)``: the kernels call them through a ``ctypes``
      callback, one parameter at a time (five calls per env and step, a few µs
      each: fine for experiments, slow for large batches; the simulator then uses
      one thread).

    The path is checked on a dense sample at construction: shapes, finiteness,
    and a non-vanishing first derivative.

    Args:
        position: :math:`p_0(s)` [m].
        velocity: :math:`dp_0/ds`.
        acceleration: :math:`d^2 p_0/ds^2`.
        length: End of the path (parameter units).
    """

    position: PathFunction
    velocity: PathFunction
    acceleration: PathFunction
    length: float = 1.0

    def __post_init__(self) -> None:
        funcs = [getattr(self, name) for name in ("position", "velocity", "acceleration")]
        for name, f in zip(("position", "velocity", "acceleration"), funcs, strict=True):
            if not callable(f):
                raise ValueError(f"path.{name}: expected a callable s -> (B, 2) array "
                                 "(or a numba-compiled s -> (x, y))")
        jitted = [is_jitted(f) for f in funcs]
        if any(jitted) and not all(jitted):
            raise ValueError("path.position / velocity / acceleration: either all three "
                             "numba-compiled or all three plain Python callables")
        object.__setattr__(self, "length", val.positive("path.length", self.length))
        try:
            if all(jitted):  # called from Python first: errors inside a C callback are lost
                for f in funcs:
                    for s in np.linspace(0.0, self.length, 5):
                        point = f(float(s))
                        if np.shape(point) != (2,):
                            raise ValueError(f"path: a numba-compiled path function returns "
                                             f"(x, y), got shape {np.shape(point)}")
            self._check_regular()
        except ValueError:
            raise
        except Exception as exc:  # user code failed on the probe
            raise ValueError(f"path: evaluating the user-supplied callables failed: {exc}") from exc

    @property
    def compiled(self) -> bool:
        """Whether the callables are numba-compiled (the kernels' fast path)."""
        return is_jitted(self.position)

    @property
    def kernel_args(self) -> tuple[int, np.ndarray, np.ndarray]:
        cache = self.__dict__.setdefault("_kernel_cache", {})
        if "args" not in cache:
            if self.compiled:
                callback = _compile_path(self.position, self.velocity, self.acceleration)
                cache["callback"] = callback  # keeps the C function alive
                cache["args"] = (NUMBA_CALLABLE, np.zeros(1),
                                 np.array([callback.address], dtype=np.int64))
            else:
                callback, address = python_callback(PATH_PROTOTYPE, self._callback)
                cache["callback"] = callback  # keeps the C function alive
                cache["args"] = (PYTHON_CALLABLE, np.zeros(1), np.array([address], dtype=np.int64))
        return cache["args"]

    def _callback(self, s: float, out_ptr: Any) -> None:
        """The C callback of Python callables (:data:`~formation_envs.jit.PATH_PROTOTYPE`)."""
        out = as_array(out_ptr, (6,))
        try:
            p, dp, ddp = self.evaluate(np.array([s]))
            out[0:2], out[2:4], out[4:6] = p[0], dp[0], ddp[0]
        except BaseException as exc:  # re-raised once the kernel returns
            record_callback_error(exc)
            out[:] = np.nan

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        if self.compiled:
            return super().evaluate(s, order)
        s = val.as_float(s)
        funcs = (self.position, self.velocity, self.acceleration)[: order + 1]
        return tuple(np.asarray(f(s), dtype=s.dtype).reshape(s.shape[0], 2) for f in funcs)

    def __getstate__(self) -> dict[str, Any]:
        # the C callbacks belong to this process
        return {k: v for k, v in self.__dict__.items() if k != "_kernel_cache"}


#: Built-in path classes by short name (used by configuration overrides and docs).
PATHS: dict[str, type[Path]] = {
    "straight": StraightPath,
    "sine": SinePath,
    "circle": CirclePath,
    "lemniscate": LemniscatePath,
    "waypoints": WaypointPath,
    "callable": CallablePath,
}
