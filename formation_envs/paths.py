r"""Leader paths :math:`p_0(s)` with analytic first and second derivatives.

A path maps its parameter :math:`s \in [0, L]` (``length``) to a point in the
plane [m]. The virtual leader moves along it with (paper, Section II)

.. math::

    \dot s_0 = \frac{c_0\, e^{-\alpha_0 \rho_0}}{\lVert p_0'(s_0) \rVert},

so its speed along the path is :math:`c_0 e^{-\alpha_0\rho_0}` [m/s] whatever the
parametrisation; a path only has to be smooth with :math:`p_0'(s) \ne 0`.

Every path is a frozen dataclass (hashable, picklable, overridable field by
field) with one vectorised method, :meth:`Path.evaluate`, over a batch of
parameters ``s`` of shape ``(B,)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import validation as val

#: Smallest admissible path speed ``||p0'(s)||``; below it the leader's speed law is singular.
MIN_PATH_SPEED = 1e-9


def _rotation(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _columns(x: np.ndarray | float, y: np.ndarray | float, n: int, dtype: np.dtype) -> np.ndarray:
    """An ``(n, 2)`` array with columns ``x`` and ``y`` (arrays or constants).

    Cheaper than ``np.stack`` for the tiny batches of a single env.
    """
    out = np.empty((n, 2), dtype=dtype)
    out[:, 0] = x
    out[:, 1] = y
    return out


class Path(ABC):
    """Base class of leader paths; subclasses are frozen dataclasses.

    Attributes:
        length: Parameter value ``L`` at which the path ends (the episode's goal).
    """

    length: float

    @abstractmethod
    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        """Position and derivatives at parameters ``s`` ``(B,)``.

        Args:
            s: Path parameters, shape ``(B,)``.
            order: Highest derivative returned (0, 1 or 2).

        Returns:
            ``order + 1`` arrays of shape ``(B, 2)``: :math:`p_0` [m],
            :math:`dp_0/ds` and :math:`d^2p_0/ds^2`.
        """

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

    def _place(self, local: list[np.ndarray]) -> tuple[np.ndarray, ...]:
        if self.heading == 0.0 and self.start == (0.0, 0.0):
            return tuple(local)
        dtype = local[0].dtype
        rot_t = _rotation(self.heading).T.astype(dtype)
        out = [local[0] @ rot_t + np.asarray(self.start, dtype=dtype)]
        out.extend(d @ rot_t for d in local[1:])
        return tuple(out)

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

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        s = val.as_float(s)
        n = s.shape[0]
        c, sn = math.cos(self.heading), math.sin(self.heading)
        out: list[np.ndarray] = [_columns(self.start[0] + c * s, self.start[1] + sn * s, n, s.dtype)]
        if order >= 1:
            out.append(_columns(c, sn, n, s.dtype))
        if order >= 2:
            out.append(np.zeros((n, 2), dtype=s.dtype))
        return tuple(out)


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

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        s = val.as_float(s)
        n, a = s.shape[0], self.amplitude
        k = 2.0 * math.pi / self.wavelength
        arg = k * s
        sin = np.sin(arg)
        local = [_columns(s, a * sin, n, s.dtype)]
        if order >= 1:
            local.append(_columns(1.0, (a * k) * np.cos(arg), n, s.dtype))
        if order >= 2:
            local.append(_columns(0.0, (-a * k * k) * sin, n, s.dtype))
        return self._place(local)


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

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", val.positive("path.radius", self.radius))
        object.__setattr__(self, "center", val.as_tuple(val.array("path.center", self.center, (2,))))
        object.__setattr__(self, "laps", val.positive("path.laps", self.laps))
        object.__setattr__(self, "start_angle", val.real("path.start_angle", self.start_angle))
        object.__setattr__(self, "clockwise", val.boolean("path.clockwise", self.clockwise))
        object.__setattr__(self, "length", 2.0 * math.pi * self.radius * self.laps)

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        s = val.as_float(s)
        sign = -1.0 if self.clockwise else 1.0
        w = sign / self.radius
        theta = self.start_angle + w * s
        c, sn = np.cos(theta), np.sin(theta)
        r, n = self.radius, s.shape[0]
        cx, cy = self.center
        out: list[np.ndarray] = [_columns(cx + r * c, cy + r * sn, n, s.dtype)]
        if order >= 1:
            out.append(_columns((-r * w) * sn, (r * w) * c, n, s.dtype))
        if order >= 2:
            out.append(_columns((-r * w * w) * c, (-r * w * w) * sn, n, s.dtype))
        return tuple(out)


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

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", val.positive("path.size", self.size))
        object.__setattr__(self, "laps", val.positive("path.laps", self.laps))
        self._validate_placement()
        object.__setattr__(self, "length", 2.0 * math.pi * self.laps)

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        s = val.as_float(s)
        a = self.size
        sin, cos = np.sin(s), np.cos(s)
        n = s.shape[0]
        sin_cos = sin * cos
        local = [_columns(a * sin, a * sin_cos, n, s.dtype)]
        if order >= 1:
            local.append(_columns(a * cos, a * (cos * cos - sin * sin), n, s.dtype))
        if order >= 2:
            local.append(_columns(-a * sin, (-4.0 * a) * sin_cos, n, s.dtype))
        return self._place(local)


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
    _knots: np.ndarray = field(init=False, repr=False, compare=False)
    _coef: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = val.array("path.waypoints", self.waypoints, (None, 2))
        if pts.shape[0] < 2:
            raise ValueError(f"path.waypoints: need at least 2 points, got {pts.shape[0]}")
        chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if chord.min() <= 1e-9:
            k = int(np.argmin(chord))
            raise ValueError(f"path.waypoints: points {k} and {k + 1} coincide")
        object.__setattr__(self, "waypoints", val.as_tuple(pts))
        knots = np.concatenate([[0.0], np.cumsum(chord)])
        n = pts.shape[0]
        # Natural spline: second derivatives M with M_0 = M_{n-1} = 0.
        mom = np.zeros((n, 2))
        if n > 2:
            h = chord
            a = np.zeros((n - 2, n - 2))
            rhs = np.zeros((n - 2, 2))
            for i in range(1, n - 1):
                r = i - 1
                a[r, r] = (h[i - 1] + h[i]) / 3.0
                if r > 0:
                    a[r, r - 1] = h[i - 1] / 6.0
                if r < n - 3:
                    a[r, r + 1] = h[i] / 6.0
                rhs[r] = (pts[i + 1] - pts[i]) / h[i] - (pts[i] - pts[i - 1]) / h[i - 1]
            mom[1:-1] = np.linalg.solve(a, rhs)
        h = chord[:, None]
        coef = np.stack(
            [
                pts[:-1],
                (pts[1:] - pts[:-1]) / h - h * (2.0 * mom[:-1] + mom[1:]) / 6.0,
                mom[:-1] / 2.0,
                (mom[1:] - mom[:-1]) / (6.0 * h),
            ],
            axis=1,
        )  # (n-1, 4, 2): p = c0 + c1 u + c2 u^2 + c3 u^3
        object.__setattr__(self, "_knots", knots)
        object.__setattr__(self, "_coef", coef)
        object.__setattr__(self, "length", float(knots[-1]))
        self._check_regular()

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        s = val.as_float(s)
        seg = np.clip(np.searchsorted(self._knots, s, side="right") - 1, 0, len(self._coef) - 1)
        knots, coef = self._knots, self._coef
        if s.dtype != knots.dtype:
            knots, coef = knots.astype(s.dtype), coef.astype(s.dtype)
        u = (s - knots[seg])[:, None]
        c = coef[seg]
        out: list[np.ndarray] = [c[:, 0] + u * (c[:, 1] + u * (c[:, 2] + u * c[:, 3]))]
        if order >= 1:
            out.append(c[:, 1] + u * (2.0 * c[:, 2] + 3.0 * u * c[:, 3]))
        if order >= 2:
            out.append(2.0 * c[:, 2] + 6.0 * u * c[:, 3])
        return tuple(out)


PathFunction = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class CallablePath(Path):
    """A user-supplied path from three vectorised callables.

    Each callable maps parameters ``s`` of shape ``(B,)`` to an array ``(B, 2)``.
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
        for name in ("position", "velocity", "acceleration"):
            if not callable(getattr(self, name)):
                raise ValueError(f"path.{name}: expected a callable s -> (B, 2) array")
        object.__setattr__(self, "length", val.positive("path.length", self.length))
        try:
            self._check_regular()
        except ValueError:
            raise
        except Exception as exc:  # user code failed on the probe
            raise ValueError(f"path: evaluating the user-supplied callables failed: {exc}") from exc

    def evaluate(self, s: np.ndarray, order: int = 2) -> tuple[np.ndarray, ...]:
        s = val.as_float(s)
        funcs = (self.position, self.velocity, self.acceleration)[: order + 1]
        return tuple(np.asarray(f(s), dtype=s.dtype).reshape(s.shape[0], 2) for f in funcs)


#: Built-in path classes by short name (used by configuration overrides and docs).
PATHS: dict[str, type[Path]] = {
    "straight": StraightPath,
    "sine": SinePath,
    "circle": CirclePath,
    "lemniscate": LemniscatePath,
    "waypoints": WaypointPath,
    "callable": CallablePath,
}
