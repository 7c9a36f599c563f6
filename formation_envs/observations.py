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
``last_action``       (2,)          the controls applied over the last step, (v, ω)         m/s, rad/s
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
from dataclasses import dataclass

import numpy as np

from .config import ScenarioConfig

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
    """

    shapes: tuple[tuple[str, tuple[int, ...]], ...]
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def from_config(cls, config: ScenarioConfig) -> ObservationLayout:
        oc = config.observation
        n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
        v_bound = config.v_max if math.isfinite(config.v_max) else oc.velocity_clip
        w_bound = config.omega_max if math.isfinite(config.omega_max) else oc.velocity_clip
        r_bound = max([r for _, _, r in config.obstacles], default=0.0)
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

    @property
    def slices(self) -> dict[str, slice]:
        """``name -> slice`` into one robot's observation vector."""
        out, start = {}, 0
        for name, shape in self.shapes:
            n = math.prod(shape)
            out[name] = slice(start, start + n)
            start += n
        return out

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

    @classmethod
    def of(cls, xy: np.ndarray, obstacles: np.ndarray, robot_radius: float) -> Geometry:
        """Compute from robot positions ``(B, m, 2)`` and obstacles ``(K, 3)``."""
        m = xy.shape[1]
        nb = xy[:, ring_index(m)] - xy[:, :, None, :]
        x, y = nb[..., 0], nb[..., 1]
        od = obstacles[:, :2] - xy[:, :, None, :]
        ox, oy = od[..., 0], od[..., 1]
        clearance = np.sqrt(ox * ox + oy * oy) - (obstacles[:, 2] + robot_radius)
        return cls(nb, np.sqrt(x * x + y * y), od, clearance)

    def take(self, idx: np.ndarray) -> Geometry:
        return Geometry(*(getattr(self, k)[idx] for k in vars(self)))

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


def _nearest(diff: np.ndarray, key: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` entries of ``diff (B, m, n, 2)`` with the smallest ``key (B, m, n)``."""
    order = np.argsort(key, axis=2, kind="stable")[:, :, :k]
    return np.take_along_axis(diff, order[..., None], axis=2)


def observe(
    config: ScenarioConfig,
    layout: ObservationLayout,
    *,
    cos: np.ndarray,
    sin: np.ndarray,
    last_controls: np.ndarray,
    s0: np.ndarray,
    leader_rel: np.ndarray,
    ref_delta: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    geometry: Geometry,
    obstacles: np.ndarray,
) -> np.ndarray:
    """Observations ``(B, m, layout.size)`` float64 of every robot (see module docstring).

    Args:
        cos, sin: ``(B, m)`` of the robots' headings.
        last_controls: ``(B, m, 2)`` controls of the last step.
        s0: ``(B,)`` leader path parameters.
        leader_rel: ``(B, m, 2)`` leader minus robot positions (world frame) [m].
        ref_delta, ref_vel, ref_acc: ``(B, m, 2)`` reference position relative to
            the robot, its velocity and acceleration, world frame.
        geometry: Pairwise geometry of the state.
        obstacles: ``(K, 3)`` obstacles.
    """
    b, m = cos.shape
    n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
    k = obstacles.shape[0]
    sl = layout.slices
    out = np.zeros((b, m, layout.size))
    world = np.empty((b, m, layout.n_vectors, 2))
    world[:, :, 0] = ref_delta
    world[:, :, 1] = ref_vel
    world[:, :, 2] = ref_acc
    world[:, :, 3] = leader_rel
    if n_nb:
        nb = geometry.neighbor_diff
        if n_nb < m - 1:
            nb = _nearest(nb, geometry.neighbor_dist, n_nb)
        world[:, :, 4:4 + n_nb] = nb
    take = min(k, n_ob)
    if n_ob:
        od, radius = geometry.obstacle_diff, obstacles[:, 2]
        if k > n_ob:
            order = np.argsort(geometry.obstacle_clearance, axis=2, kind="stable")[:, :, :n_ob]
            od, radius = np.take_along_axis(od, order[..., None], axis=2), radius[order]
        start = 4 + n_nb
        world[:, :, start:start + take] = od
        world[:, :, start + take:] = 0.0
        out[..., sl["obstacle_radius"].start:sl["obstacle_radius"].start + take] = radius
        out[..., sl["obstacle_present"].start:sl["obstacle_present"].start + take] = 1.0
    # rotate the whole block of world vectors into the body frame at once
    c, s = cos[..., None], sin[..., None]
    wx, wy = world[..., 0], world[..., 1]
    body = out[..., : 2 * layout.n_vectors].reshape(b, m, -1, 2)
    body[..., 0] = c * wx + s * wy
    body[..., 1] = c * wy - s * wx
    out[..., sl["last_action"]] = last_controls
    out[..., sl["progress"].start] = (s0 * (1.0 / config.path.length))[:, None]
    np.maximum(out, layout.low, out=out)
    np.minimum(out, layout.high, out=out)
    return out
