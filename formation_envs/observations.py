"""Egocentric per-robot observations with a named layout.

Every vector quantity is expressed in the robot's body frame (x ahead, y to
the left), rotated by :math:`R(-\\varphi_i)`. One robot's observation is the
concatenation, in this order, of

=================  ==============  =========================================================  =========
slice              shape           meaning                                                    units
=================  ==============  =========================================================  =========
``ref_pos``        (2,)            its virtual reference relative to the robot                m
``ref_vel``        (2,)            the reference's (ground) velocity                          m/s
``ref_acc``        (2,)            the reference's (ground) acceleration                      m/s²
``last_action``    (2,)            the controls applied over the last step, (v, ω)            m/s, rad/s
``leader_pos``     (2,)            the virtual leader relative to the robot                   m
``progress``       (1,)            leader's path parameter as a fraction of the path, s0/L    1
``neighbors``      (n_nb, 2)       other robots relative to this one, nearest first           m
``obstacles``      (n_ob, 4)       nearest obstacles first: centre (x, y), radius, present    m, m, 1
=================  ==============  =========================================================  =========

Empty obstacle slots (fewer obstacles than slots) are all zeros, ``present = 0``.
Positions are clipped to ``±position_clip``, velocities and the last controls
to ``±velocity_clip`` (or the control limit, if finite), accelerations to
``±acceleration_clip``, so the observation always lies in its bounded
:attr:`ObservationLayout.low`/:attr:`ObservationLayout.high` box.

:class:`ObservationLayout` exposes the slices by name (``layout["ref_pos"]``)
and :meth:`ObservationLayout.unpack` gives named views of any batch of
observations; the expert reads its inputs that way, never by magic indices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import ScenarioConfig


@dataclass(frozen=True)
class ObservationLayout:
    """Named slices of one robot's observation vector.

    Attributes:
        shapes: Ordered ``(name, shape)`` pairs.
        low, high: Bounds of the observation box, ``(size,)`` float64.
    """

    shapes: tuple[tuple[str, tuple[int, ...]], ...]
    low: np.ndarray
    high: np.ndarray

    @classmethod
    def from_config(cls, config: ScenarioConfig) -> ObservationLayout:
        oc = config.observation
        n_nb, n_ob = config.n_neighbors, config.n_observed_obstacles
        shapes = (
            ("ref_pos", (2,)),
            ("ref_vel", (2,)),
            ("ref_acc", (2,)),
            ("last_action", (2,)),
            ("leader_pos", (2,)),
            ("progress", (1,)),
            ("neighbors", (n_nb, 2)),
            ("obstacles", (n_ob, 4)),
        )
        v_bound = config.v_max if math.isfinite(config.v_max) else oc.velocity_clip
        w_bound = config.omega_max if math.isfinite(config.omega_max) else oc.velocity_clip
        radius_bound = max([r for _, _, r in config.obstacles], default=0.0)
        pc, vc, ac = oc.position_clip, oc.velocity_clip, oc.acceleration_clip
        per = {
            "ref_pos": ([-pc] * 2, [pc] * 2),
            "ref_vel": ([-vc] * 2, [vc] * 2),
            "ref_acc": ([-ac] * 2, [ac] * 2),
            "last_action": ([-v_bound, -w_bound], [v_bound, w_bound]),
            "leader_pos": ([-pc] * 2, [pc] * 2),
            "progress": ([0.0], [1.0]),
            "neighbors": ([-pc, -pc] * n_nb, [pc, pc] * n_nb),
            "obstacles": ([-pc, -pc, 0.0, 0.0] * n_ob, [pc, pc, radius_bound, 1.0] * n_ob),
        }
        low = np.concatenate([np.asarray(per[name][0], dtype=np.float64) for name, _ in shapes])
        high = np.concatenate([np.asarray(per[name][1], dtype=np.float64) for name, _ in shapes])
        low.setflags(write=False)
        high.setflags(write=False)
        return cls(shapes=shapes, low=low, high=high)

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

    def unpack(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Named views ``(..., *shape)`` of observations ``(..., size)``."""
        obs = np.asarray(obs)
        if obs.shape[-1] != self.size:
            raise ValueError(
                f"observation: expected last axis of length {self.size}, got shape {obs.shape}"
            )
        lead = obs.shape[:-1]
        return {
            name: obs[..., sl].reshape(lead + shape)
            for (name, shape), sl in zip(self.shapes, self.slices.values())
        }


def to_body(vec: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Rotate world vectors ``(B, m, ..., 2)`` into each robot's body frame.

    ``cos``/``sin`` are ``(B, m)`` of the robots' headings.
    """
    extra = vec.ndim - 3
    c = cos.reshape(cos.shape + (1,) * extra)
    s = sin.reshape(sin.shape + (1,) * extra)
    x, y = vec[..., 0], vec[..., 1]
    return np.stack([c * x + s * y, c * y - s * x], axis=-1)


@dataclass
class Geometry:
    """Pairwise geometry of one state (batched).

    Attributes:
        robot_diff: ``(B, m, m, 2)`` position of robot j minus robot i [m].
        robot_dist: ``(B, m, m)`` centre distances, ``inf`` on the diagonal [m].
        obstacle_diff: ``(B, m, K, 2)`` obstacle centre minus robot [m].
        obstacle_clearance: ``(B, m, K)`` surface-to-body clearance [m].
    """

    robot_diff: np.ndarray
    robot_dist: np.ndarray
    obstacle_diff: np.ndarray
    obstacle_clearance: np.ndarray

    @classmethod
    def of(cls, xy: np.ndarray, obstacles: np.ndarray, robot_radius: float) -> Geometry:
        """Compute from robot positions ``(B, m, 2)`` and obstacles ``(K, 3)``."""
        m = xy.shape[1]
        diff = xy[:, None, :, :] - xy[:, :, None, :]
        dist = np.sqrt(np.einsum("bijk,bijk->bij", diff, diff))
        dist[:, np.arange(m), np.arange(m)] = np.inf
        odiff = obstacles[None, None, :, :2] - xy[:, :, None, :]
        clearance = (
            np.sqrt(np.einsum("bikl,bikl->bik", odiff, odiff)) - obstacles[:, 2] - robot_radius
        )
        return cls(diff, dist, odiff, clearance)

    def take(self, idx: np.ndarray) -> Geometry:
        return Geometry(*(getattr(self, k)[idx] for k in vars(self)))

    @property
    def min_clearance(self) -> np.ndarray:
        """``(B, m)`` clearance to the nearest obstacle [m] (needs at least one obstacle)."""
        return self.obstacle_clearance.min(axis=2)

    @property
    def min_separation(self) -> np.ndarray:
        """``(B, m)`` centre distance to the nearest other robot [m] (needs m >= 2)."""
        return self.robot_dist.min(axis=2)


def observe(
    config: ScenarioConfig,
    layout: ObservationLayout,
    *,
    pose: np.ndarray,
    last_controls: np.ndarray,
    s0: np.ndarray,
    leader_xy: np.ndarray,
    ref_delta: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    geometry: Geometry,
    obstacles: np.ndarray,
) -> np.ndarray:
    """Observations ``(B, m, layout.size)`` float64 of every robot (see module docstring)."""
    b, m = pose.shape[:2]
    oc = config.observation
    pc, vc, ac = oc.position_clip, oc.velocity_clip, oc.acceleration_clip
    cos, sin = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    out = np.empty((b, m, layout.size))
    sl = layout.slices
    out[..., sl["ref_pos"]] = np.clip(to_body(ref_delta, cos, sin), -pc, pc)
    out[..., sl["ref_vel"]] = np.clip(to_body(ref_vel, cos, sin), -vc, vc)
    out[..., sl["ref_acc"]] = np.clip(to_body(ref_acc, cos, sin), -ac, ac)
    out[..., sl["last_action"]] = np.clip(last_controls, layout.low[sl["last_action"]],
                                          layout.high[sl["last_action"]])
    leader_rel = leader_xy[:, None, :] - pose[..., :2]
    out[..., sl["leader_pos"]] = np.clip(to_body(leader_rel, cos, sin), -pc, pc)
    out[..., sl["progress"]] = np.clip(s0 / config.path.length, 0.0, 1.0)[:, None, None]
    n_nb = config.n_neighbors
    if n_nb:
        order = np.argsort(geometry.robot_dist, axis=2, kind="stable")[:, :, :n_nb]
        nb = np.take_along_axis(geometry.robot_diff, order[..., None], axis=2)
        out[..., sl["neighbors"]] = np.clip(to_body(nb, cos, sin), -pc, pc).reshape(b, m, -1)
    n_ob = config.n_observed_obstacles
    if n_ob:
        k = obstacles.shape[0]
        slots = np.zeros((b, m, n_ob, 4))
        take = min(k, n_ob)
        if take:
            order = np.argsort(geometry.obstacle_clearance, axis=2, kind="stable")[:, :, :take]
            rel = np.take_along_axis(geometry.obstacle_diff, order[..., None], axis=2)
            slots[..., :take, :2] = np.clip(to_body(rel, cos, sin), -pc, pc)
            slots[..., :take, 2] = obstacles[order, 2]
            slots[..., :take, 3] = 1.0
        out[..., sl["obstacles"]] = slots.reshape(b, m, -1)
    return out
