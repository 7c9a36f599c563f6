"""Spaces of the environment views, the action decoding and the global state.

**Action mapping.** Each robot's action :math:`a \\in [-1, 1]^2` (``float32``) maps
onto the control limits by :func:`formation_envs.actions.to_controls`, the one place
that mapping is written (with ``action_mode="residual"``, as a bounded correction of
Algorithm III.1's controls for the robots' current observations; with ``"increment"`` and
``"lowpass"``, of their last commands). Non-finite actions raise ``ValueError`` (or, with
``invalid_actions="zero"``, are replaced by 0 and counted in ``info["invalid_actions"]``).
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from ..actions import needs_observations, to_controls
from ..config import ScenarioConfig
from ..observations import ObservationLayout
from ..sim import FormationSim


def observation_box(layout: ObservationLayout, dtype: str, copies: int = 1) -> spaces.Box:
    """The bounded observation space of one robot (``copies > 1``: joint, flattened)."""
    low = np.tile(layout.low, copies).astype(dtype)
    high = np.tile(layout.high, copies).astype(dtype)
    return spaces.Box(low=low, high=high, dtype=np.dtype(dtype))


def action_box(copies: int = 1) -> spaces.Box:
    """Normalised action space, ``Box(-1, 1, (2 * copies,), float32)``."""
    return spaces.Box(low=-1.0, high=1.0, shape=(2 * copies,), dtype=np.float32)


def decode_actions(sim: FormationSim, actions: np.ndarray) -> np.ndarray:
    """Normalised actions ``(B, m, 2)`` to physical controls (v [m/s], omega [rad/s]),
    with :func:`formation_envs.actions.to_controls`. Shape and finiteness are checked once,
    by ``sim.step`` (non-finite entries stay non-finite here). In the residual, increment
    and lowpass action modes the base controls come from ``sim.observe()`` (float64, the
    measured state the robots observe now, with their last commands: the same
    observations the rollout loop gives an actor).

    Raises:
        ValueError: non-numeric actions, or a last axis other than 2.
    """
    if needs_observations(sim.config):
        return to_controls(actions, sim.config, sim.observe())
    return to_controls(actions, sim.config)


def world_bound(config: ScenarioConfig) -> float:
    """Half-width [m] of the square that bounds every position in the global state."""
    pts = [np.abs(config.path.sample(512)).max(), np.abs(np.asarray(config.initial_poses)[:, :2]).max()]
    if config.obstacles:
        pts.append(np.abs(np.asarray(config.obstacles)[:, :2]).max() + config.obstacle_jitter)
    if config.procedural is not None:  # tasks drawn at every reset
        pts.append(config.procedural.extent)
    return float(math.ceil(max(pts) + config.observation.position_clip))


def state_box(config: ScenarioConfig, dtype: str) -> spaces.Box:
    """Bounds of :func:`global_state`."""
    w = world_bound(config)
    m, k = config.m, config.n_obstacles
    pose = np.tile([w, w, math.pi], m)
    r_max = max([r for _, _, r in config.obstacles], default=0.0)
    if config.procedural is not None:  # drawn obstacles, padded to a fixed number of slots
        k, r_max = config.procedural.max_obstacles, config.procedural.radius_bound
    high = np.concatenate([pose, np.full(2 * m + 2, w), [1.0], np.tile([w, w, r_max], k)])
    low = np.concatenate([-pose, np.full(2 * m + 2, -w), [0.0], np.tile([-w, -w, 0.0], k)])
    return spaces.Box(low=low.astype(dtype), high=high.astype(dtype), dtype=np.dtype(dtype))


def global_state(sim: FormationSim, box: spaces.Box) -> np.ndarray:
    """``(B, S)`` global state for centralised critics, clipped to ``box``.

    Layout: robot poses (m x [x, y, phi]), references in the world frame
    (m x [x, y]), leader position [x, y], ``s0 / L``, obstacles (K x [x, y, r]).
    """
    b = sim.num_envs
    parts = [
        sim.pose.reshape(b, -1),
        sim.refs_world.reshape(b, -1),
        sim.leader_xy,
        (sim.s0 / sim.path_length)[:, None],
        np.broadcast_to(sim.obstacles, (b, *sim.obstacles.shape[-2:])).reshape(b, -1),
    ]
    out = np.concatenate(parts, axis=1)
    return np.clip(out, box.low, box.high).astype(box.dtype)
