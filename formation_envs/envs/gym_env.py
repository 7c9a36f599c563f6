"""Gymnasium view: the centralised single-agent env (joint observation and action).

Also the reset options every view that takes ``options`` shares
(:data:`RESET_OPTIONS`, :func:`initial_poses_option`, :func:`place_robots`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ..config import ScenarioConfig
from .infos import info_arrays, joint_info
from .spaces import action_box, decode_actions, observation_box
from .view import RENDER_FPS, RENDER_MODES, SimView

#: The keys ``reset(options=...)`` accepts (the vector env also takes ``reset_mask``).
RESET_OPTIONS = ("initial_poses",)

#: ``FormationSim.max_cycles`` meaning "no truncation of the env's own" (``gym.make``'s
#: ``TimeLimit`` then ends the episodes, see :mod:`formation_envs.registration`).
NO_TIME_LIMIT = int(np.iinfo(np.int64).max)


def sets_max_cycles(scenario: str | ScenarioConfig, overrides: Mapping[str, Any]) -> bool:
    """Whether a caller chose ``max_cycles`` (a keyword, or inside the config it passed).

    Under ``gymnasium.make`` / ``make_vec`` only such a choice is a time limit of the
    env's own besides ``max_episode_steps``.
    """
    return "max_cycles" in overrides or isinstance(scenario, ScenarioConfig)


def initial_poses_option(
    options: Mapping[str, Any] | None, m: int, extra: Sequence[str] = ()
) -> np.ndarray | None:
    """The validated ``options["initial_poses"]`` as a ``(m, 3)`` float64 array, or ``None``.

    Args:
        options: ``None``, or a dict with keys from :data:`RESET_OPTIONS` (plus ``extra``).
        m: Number of robots.
        extra: Further keys the caller handles itself (e.g. ``"reset_mask"``).

    Raises:
        ValueError: ``options`` is not a dict, has an unknown key, or ``initial_poses``
            is not a finite ``(m, 3)`` array of (x [m], y [m], phi [rad]).
    """
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(f"options: expected None or a dict, got {type(options).__name__}")
    allowed = (*RESET_OPTIONS, *extra)
    unknown = sorted(str(k) for k in options if k not in allowed)
    if unknown:
        raise ValueError(f"options: unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
    if options.get("initial_poses") is None:
        return None
    try:
        poses = np.array(options["initial_poses"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"options['initial_poses']: expected numbers, got "
                         f"{options['initial_poses']!r:.60}") from exc
    if poses.shape != (m, 3) or not np.isfinite(poses).all():
        raise ValueError(f"options['initial_poses']: expected a finite array of shape ({m}, 3) "
                         f"(x [m], y [m], phi [rad] per robot), got shape {poses.shape}")
    return poses


def place_robots(sim: Any, poses: Mapping[int, np.ndarray]) -> None:
    """Move the robots of env ``b`` to ``poses[b]`` (``(m, 3)``) right after a reset of every env.

    As a reset does, the references start on the robots and the leader at ``s0 = 0``;
    the other envs keep the start they drew. Only valid straight after
    ``sim.reset()`` of all envs: :meth:`~formation_envs.sim.FormationSim.set_state`
    restarts every env's step counter.
    """
    if not poses:
        return
    pose, xt = sim.pose.copy(), sim.xt.copy()
    for b, p in poses.items():
        pose[b] = p
        xt[b] = p[:, :2] - sim.leader_xy[b]
    sim.set_state(pose, xt, sim.s0.copy(), sim.controls.copy())


class FormationGymEnv(SimView, gym.Env):
    """Centralised view of the formation task: one agent commands all ``m`` robots.

    ## Description

    The same task as :class:`~formation_envs.envs.parallel.FormationParallelEnv`
    (Egerstedt & Hu 2001: a virtual leader on a path, virtual references
    descending the formation function ``F``, unicycle robots tracking them),
    seen by a single controller. Registered as ``FormationEnvs/<Scenario>-v1``
    for every scenario, e.g. ``gymnasium.make("FormationEnvs/Triangle-v1")``.

    ## Action Space

    ``Box(-1, 1, (2 m,), float32)``: robot ``i``'s normalised ``(v, omega)`` at
    ``[2 i, 2 i + 1]``, mapped to ``v = a * v_max`` [m/s], ``omega = a * omega_max``
    [rad/s] (clipped to [-1, 1]; NaN/inf refused).

    ## Observation Space

    ``Box(low, high, (m D,), float32)``: the ``m`` egocentric robot observations
    of the ParallelEnv concatenated (robot ``i`` at ``[i D, (i + 1) D)``); the
    per-robot layout (a table with units) is in the ParallelEnv's docstring and
    in ``env.unwrapped.layout``.

    ## Rewards

    The mean over robots of the per-robot reward: ten named, bounded terms
    (tracking, formation, progress, control, smoothness, obstacle and robot margins
    and collisions, the safety filter's intervention; the table with formulas, ranges and weights is in the
    ParallelEnv's docstring), so every step's reward lies in
    ``config.rewards.bounds()`` ([-26.6, 1] by default).
    ``info["reward_<term>"]`` (e.g. ``reward_tracking``) holds each term's mean over
    robots; ``info`` also has
    ``rho (m,)``, ``F_refs``, ``F_robots``, ``leader_s``, ``path_progress``,
    ``clearance (m,)`` (if obstacles), ``separation (m,)`` (if m > 1).

    ## Starting State

    The scenario's ``initial_poses`` plus uniform noise drawn from
    :attr:`np_random` (``reset(seed=s)`` reseeds it, as Gymnasium documents:
    the same seed gives the same start, and ``env.np_random`` is the
    generator the start is drawn from); references on the robots; leader at
    the start of its path. ``reset(options={"initial_poses": poses})`` starts
    the robots at ``poses`` ``(m, 3)`` (x [m], y [m], phi [rad]) instead (the
    noise is still drawn, so later episodes do not depend on the option).
    ``options`` accepts no other key (``ValueError`` naming the allowed ones).

    ## Episode End

    Terminated when the leader reaches the end of its path (or on collision
    with ``terminate_on_collision``); truncated by the time limit.
    Constructed directly, the env truncates after ``max_cycles`` steps. Made
    with ``gymnasium.make``, the registered ``max_episode_steps`` (the
    scenario's ``max_cycles``) is the time limit (Gymnasium's ``TimeLimit``,
    ``env.spec.max_episode_steps``), ``gymnasium.make(id, max_episode_steps=N)``
    gives episodes of ``N`` steps, and a ``max_cycles=K`` keyword is a limit of
    the env's own on top: episodes end after ``min(K, N)`` steps, exactly as
    with ``gymnasium.make_vec`` (see :mod:`formation_envs.registration`).

    ## Arguments

    ``gymnasium.make(id, render_mode=None, max_episode_steps=None, **overrides)``
    with any config field as a keyword (``dt=0.02``, ``gains={"gamma": 5.0}``).
    ``gymnasium.make_vec(id, num_envs=B)`` returns the batched
    :class:`~formation_envs.envs.vector.FormationVectorEnv`.

    ## Version History

    * v1: bounded, scale-free reward; noise, drift and the test split;
      ``max_episode_steps`` registered; ``reset`` options; flat info entries.
    * v0: initial release.
    """

    joint_observations = True

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS}

    def __init__(
        self,
        scenario: str | ScenarioConfig = "triangle",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self._init_view(scenario, overrides, 1, render_mode)
        m = self.config.m
        self.observation_space = observation_box(self.layout, self.config.observation.dtype, m)
        self.action_space = action_box(m)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode (Gymnasium semantics).

        Args:
            seed: Reseeds :attr:`np_random` (``None``: keep drawing from it).
            options: ``None``, ``{}`` or ``{"initial_poses": (m, 3)}`` (see the class
                docstring); any other key raises ``ValueError``.

        Returns:
            ``(observation, info)``.
        """
        poses = initial_poses_option(options, self.config.m)
        super().reset(seed=seed)
        # The start is drawn from the env's public generator (Gymnasium's ``np_random``):
        # installed in the simulator, so that ``env.np_random = g`` takes effect too.
        self.sim.rngs[0] = self.np_random
        self.sim.reset()
        if poses is not None:
            place_robots(self.sim, {0: poses})
        if self._renderer is not None:
            self._renderer.restart(self.sim)
        return self._observation(), joint_info(info_arrays(self.sim, None), 0)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64) if not isinstance(action, np.ndarray) else action
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape}, got {a.shape}")
        u = decode_actions(self.sim, a.reshape(1, self.config.m, 2))
        result = self.sim.step(u)
        if self._renderer is not None:
            self._renderer.record(self.sim.pose[0, :, :2])
        if self.render_mode == "human":
            self.render()
        return (
            self._observation(),
            float(result.robot_means()[0][0]),
            bool(result.terminated[0]),
            bool(result.truncated[0]),
            joint_info(info_arrays(self.sim, result), 0),
        )

    def _observation(self) -> np.ndarray:
        return self.sim.observe(self._obs_dtype)[0].reshape(-1)
