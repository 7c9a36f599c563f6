"""Baselines for formation_envs: evaluate the paper's expert, train RL agents, compare them.

Command-line tools (each ``--help`` lists its options):

* ``python -m baselines.evaluate`` — run a policy (``expert``, ``random`` or a
  saved SB3 model) for N seeded episodes, print a metrics table, write JSON,
  trajectories, a figure or a video;
* ``python -m baselines.train`` — train PPO / A2C / SAC / TD3 / TQC / TRPO /
  CrossQ, or behaviour cloning (``bc``), with hyperparameters from
  ``baselines/configs/*.yaml``; compares the result with the expert;
* ``python -m baselines.compare`` — side-by-side tables (Markdown, CSV) and
  plots of several result files or run directories.

Everything evaluates through one batched rollout loop, :func:`baselines.rollout.run_episodes`,
so every policy is measured the same way on the same seeds. The library
modules import torch and stable-baselines3 only when a model is used.
"""

from __future__ import annotations

from formation_envs.metrics import METRICS, METRICS_DOC

from .models import load_actor
from .rollout import Rollout, load_rollout, run_episodes

__all__ = [
    "METRICS",
    "METRICS_DOC",
    "Rollout",
    "load_actor",
    "load_rollout",
    "run_episodes",
]
