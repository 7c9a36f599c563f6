"""formation-envs: multi-robot formation control environments after Egerstedt & Hu (2001).

Public entry points:

* :func:`simulate` — one closed-loop episode (expert, random or any policy) as a :class:`Trajectory`;
* :mod:`formation_envs.scenarios` — named, validated scenario configs;
* :class:`FormationSim` — the batched simulator behind every environment view.
"""

from __future__ import annotations

from . import formations, paths, scenarios
from .config import Gains, ObservationConfig, RewardWeights, ScenarioConfig, with_overrides
from .rollout import Trajectory, simulate
from .sim import FormationSim

__version__ = "0.1.0"

__all__ = [
    "FormationSim",
    "Gains",
    "ObservationConfig",
    "RewardWeights",
    "ScenarioConfig",
    "Trajectory",
    "__version__",
    "formations",
    "paths",
    "scenarios",
    "simulate",
    "with_overrides",
]
