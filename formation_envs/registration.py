"""Gymnasium registration of one namespaced, versioned ID per scenario."""

from __future__ import annotations

import gymnasium as gym

from . import scenarios

NAMESPACE = "FormationEnvs"
VERSION = 1


def env_id(scenario: str) -> str:
    """``"triangle_obstacle" -> "FormationEnvs/TriangleObstacle-v1"``."""
    return f"{NAMESPACE}/{scenarios.camel_case(scenario)}-v{VERSION}"


def env_ids() -> list[str]:
    """Every registered ID, in scenario order."""
    return [env_id(name) for name in scenarios.names()]


def register_envs() -> None:
    """Register every scenario (idempotent; runs on ``import formation_envs``)."""
    for name in scenarios.names():
        ident = env_id(name)
        if ident in gym.registry:
            continue
        gym.register(
            id=ident,
            entry_point="formation_envs.envs.gym_env:FormationGymEnv",
            vector_entry_point="formation_envs.envs.vector:FormationVectorEnv",
            kwargs={"scenario": name},
        )
