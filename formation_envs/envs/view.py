"""The set-up every environment view shares: config resolution, the simulator, the
observation layout and dtype, and the renderer (:class:`SimView`).

The views (PettingZoo ParallelEnv, Gymnasium Env, Gymnasium VectorEnv, SB3 VecEnv)
differ only in how they lay out arrays and dicts; their spaces are in
:mod:`~formation_envs.envs.spaces`, their infos in :mod:`~formation_envs.envs.infos`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from .. import presets, scenarios
from ..config import ScenarioConfig, with_overrides
from ..render import Renderer
from ..sim import make_sim


def resolve_config(scenario: str | ScenarioConfig, overrides: Mapping[str, Any]) -> ScenarioConfig:
    """A validated config from a scenario name or config plus keyword overrides."""
    if isinstance(scenario, ScenarioConfig):
        overrides = dict(overrides)
        if overrides.get("preset") is not None and scenario.preset is None:
            scenario = presets.apply(scenario, overrides.pop("preset"))
        return with_overrides(scenario, **overrides) if overrides else scenario
    return scenarios.get(scenario, **overrides)


RENDER_MODES = ("human", "rgb_array")
RENDER_FPS = 20


class SimView:
    """What every view builds first: config, simulator, layout, dtype, renderer.

    Every view declares ``joint_observations`` (a class attribute): True where one
    observation holds every robot's (the centralised Gymnasium views), False for
    per-robot observations. Actors (:class:`~formation_envs.actors.ExpertPolicy`) read it
    to recognise a view without importing its class.

    Args:
        scenario: Scenario name or config.
        overrides: Config field overrides.
        num_envs: Batch size of the simulator.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
    """

    joint_observations: bool = False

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
