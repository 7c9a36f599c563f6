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
``neighbor_present``  (n_nb,) or 0  1 for a real neighbour, 0 for an empty slot (the mask)  1
``last_action``       (2,)          the controls commanded for the last step, (v, ω)        m/s, rad/s
``progress``          (1,)          leader's path parameter over the path's end, s0 / L     1
====================  ============  ======================================================  ==========

*Neighbours*: when every other robot is observed (``n_nb = m - 1``, the
default up to m = 9) they come in ring order ``i+1, i+2, ... (mod m)``, which
is continuous in time and tells robots apart; with fewer slots they are the
``n_nb`` nearest, nearest first. With ``observation.neighbor_mask`` there may be more
slots than other robots (``n_nb > m - 1``): the ``m - 1`` come in ring order, the rest are
zero, and ``neighbor_present`` says which are real (without the mask the slice is empty,
size 0). *Obstacles*: when every obstacle fits in the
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
from .jit import kernel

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
    size: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        out, start = {}, 0
        for name, shape in self.shapes:
            n = math.prod(shape)
            out[name] = slice(start, start + n)
            start += n
        object.__setattr__(self, "slices", out)
        #: Length of one robot's observation vector.
        object.__setattr__(self, "size", start)

    @classmethod
    def from_config(cls, config: ScenarioConfig) -> ObservationLayout:
        oc = config.observation
        n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
        n_flags = config.n_neighbor_flags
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
            ("neighbor_present", (n_flags,), 0.0, 1.0),
            ("last_action", (2,), np.array([-v_bound, -w_bound]), np.array([v_bound, w_bound])),
            ("progress", (1,), 0.0, 1.0),
        )
        low = np.concatenate([np.broadcast_to(lo, sh).ravel() for _, sh, lo, _ in spec])
        high = np.concatenate([np.broadcast_to(hi, sh).ravel() for _, sh, _, hi in spec])
        low, high = low.astype(np.float64), high.astype(np.float64)
        low.setflags(write=False)
        high.setflags(write=False)
        return cls(shapes=tuple((name, sh) for name, sh, _, _ in spec), low=low, high=high)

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

    @property
    def min_clearance(self) -> np.ndarray:
        """``(B, m)`` clearance to the nearest obstacle [m] (needs at least one obstacle)."""
        return self.obstacle_clearance.min(axis=-1)

    @property
    def min_separation(self) -> np.ndarray:
        """``(B, m)`` centre distance to the nearest other robot [m] (needs m >= 2)."""
        return self.neighbor_dist.min(axis=-1)


# ----------------------------------------------------------------------------------------------
# Kernels
# ----------------------------------------------------------------------------------------------


@kernel(inline=True)
def neighbor(xy: np.ndarray, i: int, k: int) -> tuple:
    """Robot ``i``'s ``k``-th neighbour in ring order (robot ``(i + 1 + k) mod m``):
    ``(dx, dy, distance)`` of its position relative to robot ``i`` [m]."""
    j = (i + 1 + k) % xy.shape[0]
    dx, dy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
    return dx, dy, math.sqrt(dx * dx + dy * dy)


@kernel(inline=True)
def obstacle_offset(xy: np.ndarray, i: int, obstacles: np.ndarray, k: int,
                    robot_radius: float) -> tuple:
    """Obstacle ``k``'s centre relative to robot ``i`` and the clearance between the
    robot's body and the obstacle's surface: ``(dx, dy, clearance)`` [m]."""
    dx, dy = obstacles[k, 0] - xy[i, 0], obstacles[k, 1] - xy[i, 1]
    return dx, dy, math.sqrt(dx * dx + dy * dy) - (obstacles[k, 2] + robot_radius)


@kernel(inline=True)
def nearest_gaps(xy: np.ndarray, obstacles: np.ndarray, robot_radius: float,
                 clearance: np.ndarray, separation: np.ndarray) -> None:
    """Per robot: clearance to the nearest obstacle surface and centre distance to the
    nearest other robot [m] (``inf`` without obstacles / other robots)."""
    m = xy.shape[0]
    for i in range(m):
        clearance[i] = np.inf
        for k in range(obstacles.shape[0]):
            clearance[i] = min(clearance[i], obstacle_offset(xy, i, obstacles, k, robot_radius)[2])
        separation[i] = np.inf
        for k in range(m - 1):
            separation[i] = min(separation[i], neighbor(xy, i, k)[2])


@kernel
def _geometry_all(xy: np.ndarray, obstacles: np.ndarray, robot_radius: float,
                  nb_diff: np.ndarray, nb_dist: np.ndarray, ob_diff: np.ndarray,
                  ob_clear: np.ndarray) -> None:
    for b in range(xy.shape[0]):
        for i in range(xy.shape[1]):
            for k in range(xy.shape[1] - 1):
                nb_diff[b, i, k, 0], nb_diff[b, i, k, 1], nb_dist[b, i, k] = neighbor(xy[b], i, k)
            for k in range(obstacles.shape[0]):
                ob_diff[b, i, k, 0], ob_diff[b, i, k, 1], ob_clear[b, i, k] = obstacle_offset(
                    xy[b], i, obstacles, k, robot_radius)


def pairwise_geometry(xy: np.ndarray, obstacles: np.ndarray, robot_radius: float) -> Geometry:
    """:class:`Geometry` of positions ``xy (B, m, 2)`` [m] (obstacles ``(K, 3)``)."""
    dtype = xy.dtype
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    obstacles = np.ascontiguousarray(obstacles, dtype=np.float64).reshape(-1, 3)
    b, m, k = xy.shape[0], xy.shape[1], obstacles.shape[0]
    nb_diff, nb_dist = np.empty((b, m, max(m - 1, 0), 2)), np.empty((b, m, max(m - 1, 0)))
    ob_diff, ob_clear = np.empty((b, m, k, 2)), np.empty((b, m, k))
    _geometry_all(xy, obstacles, float(robot_radius), nb_diff, nb_dist, ob_diff, ob_clear)
    return Geometry(*(a.astype(dtype, copy=False) for a in (nb_diff, nb_dist, ob_diff, ob_clear)))


@kernel(inline=True)
def _put_vector(out: np.ndarray, b: int, i: int, at: int, x: float, y: float, c: float, s: float,
                bound: float) -> None:
    """Write the world vector ``(x, y)`` rotated into the body frame of heading
    ``(cos, sin) = (c, s)``, each component clipped to ``±bound``, at ``out[b, i, at:at + 2]``."""
    out[b, i, at] = max(min(x * c + y * s, bound), -bound)
    out[b, i, at + 1] = max(min(y * c - x * s, bound), -bound)


@kernel(inline=True)
def observe_robot(p, obstacles: np.ndarray, xy: np.ndarray, i: int, c: float, s: float, s0: float,
                  p0x: float, p0y: float, ref_x: float, ref_y: float, vel_x: float, vel_y: float,
                  acc_x: float, acc_y: float, v: float, omega: float, out: np.ndarray, b: int,
                  keys: np.ndarray, order: np.ndarray) -> None:
    """Robot ``i``'s observation (the module's table) into ``out[b, i]``.

    Args:
        p: Scenario parameters (layout offsets ``o_*``, slot counts, clips, bounds).
        obstacles: ``(K, 3)`` obstacles (x, y, radius) [m].
        xy: ``(m, 2)`` robot positions as measured [m].
        i: The robot.
        c, s: Cosine and sine of its heading as measured.
        s0: Leader path parameter.
        p0x, p0y: Leader position [m].
        ref_x, ref_y: Its reference relative to it (world frame) [m].
        vel_x, vel_y, acc_x, acc_y: The reference's velocity [m/s] and acceleration [m/s²]
            (world frame).
        v, omega: Its last commanded controls.
        out: Out ``(B, m, D)``; ``b``: the env.
        keys, order: Scratch ``(max(m, K),)`` float and int.
    """
    pc = p.position_clip
    _put_vector(out, b, i, p.o_ref, ref_x, ref_y, c, s, pc)
    _put_vector(out, b, i, p.o_vel, vel_x, vel_y, c, s, p.velocity_clip)
    _put_vector(out, b, i, p.o_acc, acc_x, acc_y, c, s, p.acceleration_clip)
    _put_vector(out, b, i, p.o_lead, p0x - xy[i, 0], p0y - xy[i, 1], c, s, pc)
    m, n_nb = xy.shape[0], p.n_nb
    if n_nb >= m - 1:  # every other robot, ring order; then the empty slots (the mask's)
        for k in range(m - 1):
            dx, dy, _ = neighbor(xy, i, k)
            _put_vector(out, b, i, p.o_nb + 2 * k, dx, dy, c, s, pc)
        for k in range(m - 1, n_nb):
            out[b, i, p.o_nb + 2 * k] = 0.0
            out[b, i, p.o_nb + 2 * k + 1] = 0.0
    elif n_nb > 0:  # the n_nb nearest, nearest first (ties: ring order)
        for k in range(m - 1):
            keys[k] = neighbor(xy, i, k)[2]
        _select_smallest(keys, m - 1, n_nb, order)
        for k in range(n_nb):
            dx, dy, _ = neighbor(xy, i, order[k])
            _put_vector(out, b, i, p.o_nb + 2 * k, dx, dy, c, s, pc)
    n_ob, n_k = p.n_ob, obstacles.shape[0]
    if n_ob > 0:
        take = min(n_k, n_ob)
        if n_k > n_ob:  # the n_ob nearest by clearance, nearest first (ties: scenario order)
            for k in range(n_k):
                keys[k] = obstacle_offset(xy, i, obstacles, k, p.robot_radius)[2]
            _select_smallest(keys, n_k, n_ob, order)
        else:
            for k in range(take):
                order[k] = k
        for k in range(n_ob):
            if k < take:
                dx, dy, _ = obstacle_offset(xy, i, obstacles, order[k], p.robot_radius)
                _put_vector(out, b, i, p.o_ob + 2 * k, dx, dy, c, s, pc)
                out[b, i, p.o_rad + k] = obstacles[order[k], 2]
                out[b, i, p.o_pres + k] = 1.0
            else:
                out[b, i, p.o_ob + 2 * k] = 0.0
                out[b, i, p.o_ob + 2 * k + 1] = 0.0
                out[b, i, p.o_rad + k] = 0.0
                out[b, i, p.o_pres + k] = 0.0
    for k in range(p.n_flags):
        out[b, i, p.o_nbp + k] = 1.0 if k < m - 1 else 0.0
    out[b, i, p.o_act] = max(min(v, p.v_bound), -p.v_bound)
    out[b, i, p.o_act + 1] = max(min(omega, p.omega_bound), -p.omega_bound)
    out[b, i, p.o_prog] = min(s0 * (1.0 / p.length), 1.0)


@kernel(inline=True)
def _select_smallest(keys: np.ndarray, n_keys: int, n: int, order: np.ndarray) -> None:
    """``order[:n]``: indices of the ``n`` smallest of ``keys[:n_keys]``, ascending, ties by
    index (what a stable argsort gives)."""
    for k in range(n):
        best = -1
        for j in range(n_keys):
            taken = False
            for q in range(k):
                if order[q] == j:
                    taken = True
            if not taken and (best < 0 or keys[j] < keys[best]):
                best = j
        order[k] = best
