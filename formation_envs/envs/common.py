"""Plumbing shared by every environment view of :class:`~formation_envs.sim.FormationSim`.

The views (PettingZoo ParallelEnv, Gymnasium Env, Gymnasium VectorEnv, SB3
VecEnv) differ only in how they lay out arrays and dicts; everything else —
config resolution, the action mapping, spaces, the global state and the info
read-outs — is here, once.

**Action mapping.** Each robot's action :math:`a \\in [-1, 1]^2` (``float32``) maps
onto the control limits by :func:`formation_envs.actors.to_controls`, the one place
that mapping is written. Non-finite actions raise ``ValueError`` (or, with
``invalid_actions="zero"``, are replaced by 0 and counted in ``info["invalid_actions"]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from .. import scenarios
from ..actors import to_controls
from ..config import ScenarioConfig, with_overrides
from ..observations import ObservationLayout
from ..render import Renderer
from ..rewards import REWARD_TERMS
from ..sim import FormationSim, StepResult, make_sim


def resolve_config(scenario: str | ScenarioConfig, overrides: Mapping[str, Any]) -> ScenarioConfig:
    """A validated config from a scenario name or config plus keyword overrides."""
    if isinstance(scenario, ScenarioConfig):
        return with_overrides(scenario, **overrides) if overrides else scenario
    return scenarios.get(scenario, **overrides)


RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 20


class SimView:
    """What every view builds first: config, simulator, layout, dtype, renderer.

    Args:
        scenario: Scenario name or config.
        overrides: Config field overrides.
        num_envs: Batch size of the simulator.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
    """

    def _init_view(
        self,
        scenario: str | ScenarioConfig,
        overrides: Mapping[str, Any],
        num_envs: int,
        render_mode: str | None,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode: must be None, 'human' or 'rgb_array', got {render_mode!r}")
        self.config = resolve_config(scenario, overrides)
        self.sim = make_sim(self.config, num_envs=num_envs)
        self.layout = self.sim.layout
        self.render_mode = render_mode
        self._obs_dtype = np.dtype(self.config.observation.dtype)
        self._renderer = (
            Renderer(self.config, render_mode, fps=RENDER_FPS) if render_mode is not None else None
        )

    def render(self):
        """A uint8 ``(H, W, 3)`` frame (``rgb_array``), ``None`` (``human``: drawn in a window)."""
        if self._renderer is None:
            gymnasium.logger.warn("render() called with render_mode=None; nothing to draw")
            return None
        return self._renderer.draw_sim(self.sim)

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()


def agent_names(m: int) -> list[str]:
    """``["robot_0", ..., "robot_{m-1}"]``."""
    return [f"robot_{i}" for i in range(m)]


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
    with :func:`formation_envs.actors.to_controls`. Shape and finiteness are checked once,
    by ``sim.step`` (non-finite entries stay non-finite here).

    Raises:
        ValueError: non-numeric actions, or a last axis other than 2.
    """
    return to_controls(actions, sim.config)


def world_bound(config: ScenarioConfig) -> float:
    """Half-width [m] of the square that bounds every position in the global state."""
    pts = [np.abs(config.path.sample(512)).max(), np.abs(np.asarray(config.initial_poses)[:, :2]).max()]
    if config.obstacles:
        pts.append(np.abs(np.asarray(config.obstacles)[:, :2]).max())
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
        (sim.s0 / sim.coordination.length)[:, None],
        np.broadcast_to(sim.obstacles, (b, *sim.obstacles.shape[-2:])).reshape(b, -1),
    ]
    out = np.concatenate(parts, axis=1)
    return np.clip(out, box.low, box.high).astype(box.dtype)


#: Per-robot info keys (each a float), besides the reward terms.
AGENT_INFO_KEYS = ("rho", "clearance", "separation")
#: ``clearance`` reported in a drawn task without obstacles (procedural) [m]: infos stay finite.
NO_OBSTACLE_CLEARANCE = 1e3
#: Per-env info keys shared by all robots (floats).
ENV_INFO_KEYS = ("F_refs", "F_robots", "leader_s", "path_progress")
#: Per-env counters (ints): non-finite action entries replaced this episode, and the
#: descent safeguard's substep doublings in the last step (-1: leader and references held).
COUNTER_KEYS = ("invalid_actions", "refinements")
#: Prefix of the flat reward-term info keys: ``info["reward_tracking"]`` etc.
REWARD_INFO_PREFIX = "reward_"


def reward_info_key(term: str) -> str:
    """The info key of a reward term: ``"tracking"`` -> ``"reward_tracking"``."""
    return REWARD_INFO_PREFIX + term


def reward_info_keys() -> tuple[str, ...]:
    """The info keys of every term in :data:`~formation_envs.rewards.REWARD_TERMS`, in order."""
    return tuple(reward_info_key(t) for t in REWARD_TERMS)


def info_arrays(sim: FormationSim, result: StepResult | None) -> dict[str, Any]:
    """Batched read-outs for infos: ``(B, m)`` or ``(B,)`` arrays and reward terms.

    Internal to the views (the infos themselves are flat, see :func:`agent_info`).
    Keys: ``rho``, ``clearance`` (if obstacles; :data:`NO_OBSTACLE_CLEARANCE` in a drawn
    task without any), ``separation`` (if m > 1),
    ``F_refs``, ``F_robots``, ``leader_s``, ``path_progress`` (s0 / L),
    ``invalid_actions``, ``refinements`` and ``rewards`` (dict term -> ``(B, m)``
    array; zeros after a reset).
    """
    met = sim.metrics(full=False)
    out: dict[str, Any] = {k: met[k] for k in AGENT_INFO_KEYS if k in met}
    if "clearance" in out:
        out["clearance"] = np.minimum(out["clearance"], NO_OBSTACLE_CLEARANCE)
    out["F_refs"], out["F_robots"], out["leader_s"] = met["F_refs"], met["F_robots"], sim.s0
    out["path_progress"] = np.minimum(sim.s0 / sim.coordination.length, 1.0)
    out["invalid_actions"] = sim.invalid_actions
    shape = (sim.num_envs, sim.m)
    if result is None:
        out["refinements"] = np.zeros(sim.num_envs, dtype=np.int64)
        out["rewards"] = {t: np.zeros(shape) for t in REWARD_TERMS}
    else:
        out["refinements"] = result.refinements
        out["rewards"] = result.terms
    return out


def agent_info(arrays: Mapping[str, Any], b: int, i: int) -> dict[str, float | int]:
    """The info dict of robot ``i`` of env ``b``: flat, one Python number per key.

    Flat so that clients that build specs from the first infos (TorchRL's
    ``PettingZooWrapper``) can: the keys of :data:`AGENT_INFO_KEYS` present,
    :data:`ENV_INFO_KEYS` (floats), :data:`COUNTER_KEYS` (ints) and one float
    ``reward_<term>`` per reward term (its sum is the robot's reward).
    """
    info: dict[str, float | int] = {k: float(arrays[k][b, i]) for k in AGENT_INFO_KEYS if k in arrays}
    for k in ENV_INFO_KEYS:
        info[k] = float(arrays[k][b])
    for k in COUNTER_KEYS:
        info[k] = int(arrays[k][b])
    for t, v in arrays["rewards"].items():
        info[reward_info_key(t)] = float(v[b, i])
    return info


def joint_info(arrays: Mapping[str, Any], b: int) -> dict[str, Any]:
    """The info dict of env ``b`` for the centralised view.

    Same keys as :func:`agent_info`; per-robot values are ``(m,)`` arrays and
    ``reward_<term>`` is the term's mean over robots (the joint reward is their sum).
    Every value is a numpy value with a ``dtype`` (``float64``/``int64`` scalars,
    ``float64`` arrays), as TorchRL's ``default_info_dict_reader`` requires.
    """
    info: dict[str, Any] = {k: np.array(arrays[k][b]) for k in AGENT_INFO_KEYS if k in arrays}
    for k in ENV_INFO_KEYS:
        info[k] = np.float64(arrays[k][b])
    for k in COUNTER_KEYS:
        info[k] = np.int64(arrays[k][b])
    for t, v in arrays["rewards"].items():
        info[reward_info_key(t)] = np.float64(v[b].mean())
    return info
