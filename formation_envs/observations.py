"""Egocentric per-robot observations with a named layout.

Every vector is expressed in the robot's body frame (x ahead, y to the left),
i.e. rotated by :math:`R(-\\varphi_i)`. One robot's observation is, in order:

====================  ============  ======================================================  ==========
slice                 shape         meaning                                                 units
====================  ============  ======================================================  ==========
``ref_pos``           (2,)          its virtual reference relative to the robot             m
``ref_vel``           (2,)          the reference's (ground) velocity                       m/s
``ref_acc``           (2,)          the reference's (ground) acceleration                   m/s²
``leader_pos``        (2,)          the virtual leader relative to the robot                m
``neighbors``         (n_nb, 2)     other robots relative to this one (see below)           m
``obstacles``         (n_ob, 2)     obstacle centres relative to the robot (see below)      m
``obstacle_radius``   (n_ob,)       their radii (0 in empty slots)                          m
``obstacle_present``  (n_ob,)       1 for a real obstacle, 0 for an empty slot              1
``last_action``       (2,)          the controls commanded for the last step, (v, ω)        m/s, rad/s
``progress``          (1,)          leader's path parameter over the path's end, s0 / L     1
====================  ============  ======================================================  ==========

*Neighbours*: when every other robot is observed (``n_nb = m - 1``, the
default up to m = 9) they come in ring order ``i+1, i+2, ... (mod m)``, which
is continuous in time and tells robots apart; with fewer slots they are the
``n_nb`` nearest, nearest first. *Obstacles*: when every obstacle fits in the
slots they keep the scenario's order (empty slots last, all zeros); otherwise
the ``n_ob`` nearest by clearance, nearest first.

Positions are clipped to ``±position_clip``, velocities to ``±velocity_clip``,
accelerations to ``±acceleration_clip``, the last controls to the control limits
(or ``±velocity_clip`` when unlimited), so an observation always lies in its box
:attr:`ObservationLayout.low` / :attr:`ObservationLayout.high`.

:class:`ObservationLayout` names the slices (``layout["ref_pos"]``) and
:meth:`ObservationLayout.unpack` gives named views of any batch of observations;
the expert reads its inputs that way, never by magic indices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config import ScenarioConfig
from .dynamics import as_complex, as_real

#: Slices holding body-frame 2-vectors, in layout order (one contiguous block).
VECTOR_SLICES: tuple[str, ...] = (
    "ref_pos", "ref_vel", "ref_acc", "leader_pos", "neighbors", "obstacles",
)


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices of one robot's observation vector.

    Attributes:
        shapes: Ordered ``(name, shape)`` pairs.
        low, high: Bounds of the observation box, ``(size,)`` float64 (read-only).
        slices: ``name -> slice`` into one robot's observation vector.
    """

    shapes: tuple[tuple[str, tuple[int, ...]], ...]
    low: np.ndarray
    high: np.ndarray
    slices: dict[str, slice] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        out, start = {}, 0
        for name, shape in self.shapes:
            n = math.prod(shape)
            out[name] = slice(start, start + n)
            start += n
        object.__setattr__(self, "slices", out)

    @classmethod
    def from_config(cls, config: ScenarioConfig) -> ObservationLayout:
        oc = config.observation
        n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
        v_bound = config.v_max if math.isfinite(config.v_max) else oc.velocity_clip
        w_bound = config.omega_max if math.isfinite(config.omega_max) else oc.velocity_clip
        r_bound = (max([r for _, _, r in config.obstacles], default=0.0)
                   if oc.max_obstacle_radius is None else oc.max_obstacle_radius)
        pc, vc, ac = oc.position_clip, oc.velocity_clip, oc.acceleration_clip
        spec = (  # name, shape, low, high (per entry)
            ("ref_pos", (2,), -pc, pc),
            ("ref_vel", (2,), -vc, vc),
            ("ref_acc", (2,), -ac, ac),
            ("leader_pos", (2,), -pc, pc),
            ("neighbors", (n_nb, 2), -pc, pc),
            ("obstacles", (n_ob, 2), -pc, pc),
            ("obstacle_radius", (n_ob,), 0.0, r_bound),
            ("obstacle_present", (n_ob,), 0.0, 1.0),
            ("last_action", (2,), np.array([-v_bound, -w_bound]), np.array([v_bound, w_bound])),
            ("progress", (1,), 0.0, 1.0),
        )
        low = np.concatenate([np.broadcast_to(lo, sh).ravel() for _, sh, lo, _ in spec])
        high = np.concatenate([np.broadcast_to(hi, sh).ravel() for _, sh, _, hi in spec])
        low, high = low.astype(np.float64), high.astype(np.float64)
        low.setflags(write=False)
        high.setflags(write=False)
        return cls(shapes=tuple((name, sh) for name, sh, _, _ in spec), low=low, high=high)

    @property
    def size(self) -> int:
        """Length of one robot's observation vector."""
        return int(sum(math.prod(s) for _, s in self.shapes))

    def bounds(self, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
        """``low, high`` as ``(D, 1, 1)`` arrays of ``dtype`` (for the feature-major buffer)."""
        cache = self.__dict__.setdefault("_bounds", {})
        key = np.dtype(dtype)
        if key not in cache:
            cache[key] = (self.low[:, None, None].astype(key), self.high[:, None, None].astype(key))
        return cache[key]

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    @property
    def n_vectors(self) -> int:
        """Number of body-frame 2-vectors at the start of the layout."""
        return self.slices[VECTOR_SLICES[-1]].stop // 2

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Named views ``(..., *shape)`` of observations ``(..., size)``."""
        obs = np.asarray(obs)
        if obs.ndim == 0 or obs.shape[-1] != self.size:
            raise ValueError(
                f"observation: expected a last axis of length {self.size}, got shape {obs.shape}"
            )
        lead = obs.shape[:-1]
        return {
            name: obs[..., sl].reshape(lead + shape)
            for (name, shape), sl in zip(self.shapes, self.slices.values(), strict=True)
        }


def _min_last(a: np.ndarray) -> np.ndarray:
    """Minimum over a short last axis.

    numpy reduces a short contiguous last axis one row at a time (~30 ns a row);
    an unrolled elementwise minimum is vectorised over all rows instead.
    """
    n = a.shape[-1]
    if n > 16:
        return a.min(axis=-1)
    out = a[..., 0].copy()
    for j in range(1, n):
        np.minimum(out, a[..., j], out=out)
    return out


def ring_index(m: int) -> np.ndarray:
    """``(m, m - 1)``: row i lists robots ``i+1, ..., i+m-1 (mod m)``."""
    return (np.arange(m)[:, None] + np.arange(1, m)[None, :]) % m


@dataclass
class Geometry:
    """Robot-robot and robot-obstacle geometry of one state (batched).

    Attributes:
        neighbor_diff: ``(B, m, m-1, 2)`` other robots minus this one, ring order [m].
        neighbor_dist: ``(B, m, m-1)`` their centre distances [m].
        obstacle_diff: ``(B, m, K, 2)`` obstacle centres minus robot [m].
        obstacle_clearance: ``(B, m, K)`` distance from body to obstacle surface [m].
    """

    neighbor_diff: np.ndarray
    neighbor_dist: np.ndarray
    obstacle_diff: np.ndarray
    obstacle_clearance: np.ndarray

    def put(self, idx: np.ndarray, other: Geometry) -> None:
        for k in vars(self):
            getattr(self, k)[idx] = getattr(other, k)

    @property
    def min_clearance(self) -> np.ndarray:
        """``(B, m)`` clearance to the nearest obstacle [m] (needs at least one obstacle)."""
        return _min_last(self.obstacle_clearance)

    @property
    def min_separation(self) -> np.ndarray:
        """``(B, m)`` centre distance to the nearest other robot [m] (needs m >= 2)."""
        return _min_last(self.neighbor_dist)


class GeometryKernel:
    """Computes :class:`Geometry` with two small matrix products per state.

    The flattened positions ``(B, 2m)`` times a constant 0/±1 matrix give every
    neighbour difference (ring order) and every robot-to-obstacle difference in
    one BLAS call each; a second product sums the squared components.

    Args:
        m: Number of robots.
        obstacles: ``(K, 3)`` obstacles (x, y, radius) [m].
        robot_radius: Body radius [m].
    """

    def __init__(self, m: int, obstacles: np.ndarray, robot_radius: float) -> None:
        self.m, self.k = m, obstacles.shape[0]
        dt = obstacles.dtype if obstacles.dtype == np.float32 else np.dtype(np.float64)
        ring = ring_index(m)
        nb = np.zeros((m, max(m - 1, 0), 2, m, 2))  # [i, slot, comp] <- [robot, comp]
        rep = np.zeros((m, self.k, 2, m, 2))
        for i in range(m):
            for c in range(2):
                nb[i, :, c, i, c] = -1.0
                nb[i, np.arange(m - 1), c, ring[i], c] += 1.0
                rep[i, :, c, i, c] = -1.0
        self._nb = np.ascontiguousarray(nb.reshape(-1, 2 * m).T, dtype=dt)
        self._ob = np.ascontiguousarray(rep.reshape(-1, 2 * m).T, dtype=dt)
        self._ob_xy = np.tile(obstacles[:, :2].reshape(-1), m).astype(dt)
        self._ob_reach = np.tile(obstacles[:, 2] + robot_radius, m).astype(dt)
        self._sum_nb = np.kron(np.eye(m * max(m - 1, 0)), np.ones((2, 1))).astype(dt)
        self._sum_ob = np.kron(np.eye(m * self.k), np.ones((2, 1))).astype(dt)

    def __call__(self, xy: np.ndarray) -> Geometry:
        b, m, k = xy.shape[0], self.m, self.k
        flat = xy.reshape(b, 2 * m)
        nb = flat @ self._nb
        dist = np.sqrt((nb * nb) @ self._sum_nb)
        od = flat @ self._ob
        od += self._ob_xy
        clearance = np.sqrt((od * od) @ self._sum_ob)
        clearance -= self._ob_reach
        return Geometry(
            nb.reshape(b, m, m - 1, 2),
            dist.reshape(b, m, m - 1),
            od.reshape(b, m, k, 2),
            clearance.reshape(b, m, k),
        )


def _nearest(diff: np.ndarray, key: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` entries of ``diff (B, m, n, 2)`` with the smallest ``key (B, m, n)``."""
    order = np.argsort(key, axis=2, kind="stable")[:, :, :k]
    return np.take_along_axis(diff, order[..., None], axis=2)


def _clip(a: np.ndarray, bound: float) -> None:
    """Clip ``a`` to ``[-bound, bound]`` in place (np.clip's wrapper is slow on tiny arrays)."""
    np.minimum(a, bound, out=a)
    np.maximum(a, -bound, out=a)


def observe(
    config: ScenarioConfig,
    layout: ObservationLayout,
    *,
    heading: np.ndarray,
    last_controls: np.ndarray,
    s0: np.ndarray,
    leader_rel: np.ndarray,
    ref_delta: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    geometry: Geometry,
    obstacles: np.ndarray,
    dtype: np.dtype | str = np.float64,
) -> np.ndarray:
    """Observations ``(B, m, layout.size)`` of every robot (see module docstring).

    Args:
        heading: ``(B, m)`` complex unit headings :math:`e^{i\varphi}`.
        last_controls: ``(B, m, 2)`` controls of the last step.
        s0: ``(B,)`` leader path parameters.
        leader_rel: ``(B, m, 2)`` leader minus robot positions (world frame) [m].
        ref_delta, ref_vel, ref_acc: ``(B, m, 2)`` reference position relative to
            the robot, its velocity and acceleration, world frame.
        geometry: Pairwise geometry of the state.
        obstacles: ``(K, 3)`` obstacles.
        dtype: dtype of the returned array (computed in the inputs' precision, cast once).
    """
    b, m = heading.shape
    n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
    k = obstacles.shape[0]
    sl = layout.slices
    nv = layout.n_vectors
    oc = config.observation
    # Every world vector as a complex number, vector-major (nv, B, m): the rotation into
    # the body frames is then one multiplication by conj(e^{i phi}) broadcast over the
    # leading axis (fast in numpy), and the block is written into the output once.
    world = np.empty((nv, b, m), dtype=heading.dtype)
    world[0] = as_complex(ref_delta)
    world[1] = as_complex(ref_vel)
    world[2] = as_complex(ref_acc)
    world[3] = as_complex(leader_rel)
    if n_nb:
        nb, key = geometry.neighbor_diff, geometry.neighbor_dist
        if n_nb < m - 1:
            nb = _nearest(nb, key, n_nb)
        world[4:4 + n_nb] = as_complex(nb).transpose(2, 0, 1)
    out = np.empty((b, m, layout.size), dtype=dtype)
    if n_ob:
        take = min(k, n_ob)
        od, radius = geometry.obstacle_diff, obstacles[:, 2]
        r0, p0 = sl["obstacle_radius"].start, sl["obstacle_present"].start
        if k > n_ob:
            order = np.argsort(geometry.obstacle_clearance, axis=2, kind="stable")[:, :, :n_ob]
            od = np.take_along_axis(od, order[..., None], axis=2)
            out[..., r0:r0 + n_ob] = radius[order]
        else:
            out[..., r0:r0 + take] = radius
            out[..., r0 + take:r0 + n_ob] = 0.0
        start = 4 + n_nb
        world[start:start + take] = as_complex(od).transpose(2, 0, 1)
        world[start + take:] = 0.0
        out[..., p0:p0 + take] = 1.0
        out[..., p0 + take:p0 + n_ob] = 0.0
    world *= np.conj(heading)
    parts = as_real(world)  # (nv, B, m, 2)
    _clip(parts[0], oc.position_clip)
    _clip(parts[1], oc.velocity_clip)
    _clip(parts[2], oc.acceleration_clip)
    _clip(parts[3:], oc.position_clip)
    as_complex(out[..., : 2 * nv].reshape(b, m, nv, 2))[...] = world.transpose(1, 2, 0)
    a0 = sl["last_action"].start
    for j in (0, 1):  # per component: scalar bounds keep the operands contiguous
        np.minimum(last_controls[..., j], layout.high[a0 + j], out=out[..., a0 + j])
        np.maximum(out[..., a0 + j], layout.low[a0 + j], out=out[..., a0 + j])
    out[..., sl["progress"].start] = np.minimum(s0 * (1.0 / config.path.length), 1.0)[:, None]
    return out
