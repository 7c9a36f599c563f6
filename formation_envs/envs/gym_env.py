"""Gymnasium view: the centralised single-agent env (joint observation and action)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..config import ScenarioConfig
from .common import (
    RENDER_FPS,
    RENDER_MODES,
    SimView,
    action_box,
    decode_actions,
    info_arrays,
    joint_info,
    observation_box,
)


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

    The mean over robots of the per-robot reward (tracking, formation,
    progress, control effort, collisions; weights in ``config.rewards``).
    ``info["reward_<term>"]`` (e.g. ``reward_tracking``) holds each term's mean over
    robots; ``info`` also has
    ``rho (m,)``, ``F_refs``, ``F_robots``, ``leader_s``, ``path_progress``,
    ``clearance (m,)`` (if obstacles), ``separation (m,)`` (if m > 1).

    ## Starting State

    The scenario's ``initial_poses`` plus seeded uniform noise; references on
    the robots; leader at the start of its path.

    ## Episode End

    Terminated when the leader reaches the end of its path (or on collision
    with ``terminate_on_collision``); truncated after ``max_cycles`` steps.

    ## Arguments

    ``gymnasium.make(id, render_mode=None, **overrides)`` with any config field
    as a keyword (``dt=0.02``, ``gains={"gamma": 5.0}``, ``max_cycles=300``).
    ``gymnasium.make_vec(id, num_envs=B)`` returns the batched
    :class:`~formation_envs.envs.vector.FormationVectorEnv`.

    ## Version History

    * v0: initial release.
    """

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

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.sim.reset(seeds=None if seed is None else [seed])
        self._np_random = self.sim._rngs[0]  # the generator the start noise is drawn from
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
            float(result.reward[0].mean()),
            bool(result.terminated[0]),
            bool(result.truncated[0]),
            joint_info(info_arrays(self.sim, result), 0),
        )


    def _observation(self) -> np.ndarray:
        return self.sim.observe(self._obs_dtype)[0].reshape(-1)
