"""formation-envs: multi-robot formation control environments after Egerstedt & Hu (2001).

Public entry points:

* :func:`parallel_env` / :func:`env` — PettingZoo ParallelEnv / AEC env, one agent per robot;
* ``gymnasium.make("FormationEnvs/Triangle-v1")`` — the centralised Gymnasium view (IDs are
  registered on import), ``gymnasium.make_vec`` — the batched vector env;
* :class:`ExpertPolicy` — Algorithm III.1 as a policy with SB3's ``predict`` signature;
* :func:`simulate` — one closed-loop episode as a :class:`Trajectory`;
* :mod:`formation_envs.scenarios` — named, validated scenario configs;
* :class:`FormationSim` — the batched simulator behind every view.
"""

from __future__ import annotations

from . import formations, paths, scenarios
from .actors import Actor, ExpertPolicy, RandomPolicy, ZeroPolicy
from .config import Gains, ObservationConfig, RewardWeights, ScenarioConfig, with_overrides
from .envs import (
    FormationGymEnv,
    FormationParallelEnv,
    FormationVectorEnv,
    env,
    parallel_env,
    raw_env,
)
from .registration import env_id, env_ids, register_envs
from .rollout import Trajectory, simulate
from .sim import FormationSim

__version__ = "0.2.0"

register_envs()

__all__ = [
    "Actor",
    "ExpertPolicy",
    "FormationGymEnv",
    "FormationParallelEnv",
    "FormationSim",
    "FormationVectorEnv",
    "Gains",
    "ObservationConfig",
    "RandomPolicy",
    "RewardWeights",
    "ScenarioConfig",
    "Trajectory",
    "ZeroPolicy",
    "__version__",
    "env",
    "env_id",
    "env_ids",
    "formations",
    "parallel_env",
    "paths",
    "raw_env",
    "register_envs",
    "scenarios",
    "simulate",
    "with_overrides",
]
