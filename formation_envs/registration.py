"""Gymnasium registration of one namespaced, versioned ID per scenario.

**One time limit.** Each ID is registered with ``max_episode_steps`` = the
scenario's ``max_cycles``, and it means the same in both constructors:

* ``gymnasium.make(id)`` wraps the env in Gymnasium's ``TimeLimit`` with it
  (``make(id, max_episode_steps=N)``: with ``N``; ``-1``: no ``TimeLimit``);
  the env itself then does not truncate (:func:`make_env`), so ``N`` larger
  than the scenario's ``max_cycles`` gives ``N``-step episodes too;
* ``gymnasium.make_vec(id)`` passes it to
  :class:`~formation_envs.envs.vector.FormationVectorEnv`
  (:func:`make_vector_env`), which truncates exactly like ``TimeLimit``
  (``truncated`` once ``N`` steps have passed, even on the step that terminates).

A ``max_cycles=K`` keyword (a config field) is a limit of the env's own on top
of that, in both: episodes end after ``min(K, N)`` steps. Both report
``env.spec.max_episode_steps == N`` (``None`` for ``-1``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from . import scenarios
from .config import ScenarioConfig
from .envs.gym_env import NO_TIME_LIMIT, FormationGymEnv, sets_max_cycles
from .envs.vector import FormationVectorEnv

NAMESPACE = "FormationEnvs"
VERSION = 1


def env_id(scenario: str) -> str:
    """``"triangle_obstacle" -> "FormationEnvs/TriangleObstacle-v1"``."""
    return f"{NAMESPACE}/{scenarios.camel_case(scenario)}-v{VERSION}"


def env_ids() -> list[str]:
    """Every registered ID, in scenario order."""
    return [env_id(name) for name in scenarios.names()]


def make_env(scenario: str | ScenarioConfig = "triangle", render_mode: str | None = None,
             **overrides: Any):
    """``gymnasium.make``'s entry point: a :class:`~formation_envs.envs.gym_env.FormationGymEnv`
    that leaves truncation to ``make``'s ``TimeLimit``, unless ``max_cycles`` was given."""
    env = FormationGymEnv(scenario, render_mode=render_mode, **overrides)
    if not sets_max_cycles(scenario, overrides):
        env.sim.max_cycles = NO_TIME_LIMIT
    return env


def make_vector_env(scenario: str | ScenarioConfig = "triangle", num_envs: int = 1,
                    render_mode: str | None = None, max_episode_steps: int | None = None,
                    **overrides: Any):
    """``gymnasium.make_vec``'s entry point: a :class:`~formation_envs.envs.vector.FormationVectorEnv`
    whose time limit is ``max_episode_steps`` as ``gymnasium.make`` reads it (``None``: the
    registered value, ``-1``: none), with ``max_cycles``, if given, as its own limit."""
    if max_episode_steps is None:  # what register_envs() registered for this scenario
        max_episode_steps = (scenario.max_cycles if isinstance(scenario, ScenarioConfig)
                             else scenarios.max_cycles(scenario))
    return FormationVectorEnv(scenario, num_envs=num_envs, render_mode=render_mode,
                              max_episode_steps=max_episode_steps, **overrides)


def register_envs() -> None:
    """Register every scenario (idempotent; runs on ``import formation_envs``)."""
    for name in scenarios.names():
        ident = env_id(name)
        if ident in gym.registry:
            continue
        gym.register(
            id=ident,
            entry_point="formation_envs.registration:make_env",
            vector_entry_point="formation_envs.registration:make_vector_env",
            max_episode_steps=scenarios.max_cycles(name),  # no config is built at import
            kwargs={"scenario": name},
        )
