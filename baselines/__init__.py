"""Baselines for formation_envs: evaluate the paper's expert, train RL agents, compare them.

Command-line tools (each ``--help`` lists its options):

* ``python -m baselines.evaluate`` — run a policy (``expert``, ``random``, ``zero`` or a
  saved SB3 or RLlib model) for N seeded episodes, print a metrics table, write JSON,
  trajectories, a figure or a video;
* ``python -m baselines.train`` — train PPO / A2C / SAC / TD3 / TQC / TRPO /
  CrossQ, or behaviour cloning (``bc``), with hyperparameters from
  ``baselines/configs/*.yaml`` (or multi-agent PPO with RLlib, ``--framework rllib``);
  compares the result with the expert;
* ``python -m baselines.compare`` — side-by-side tables (Markdown, CSV) and
  plots of several result files or run directories.

Everything evaluates through one batched rollout loop, :func:`baselines.rollout.run_episodes`,
so every policy is measured the same way on the same seeds. The library
modules import torch and stable-baselines3 only when a model is used.

Layers (no module imports one that imports it back; ``tests/test_baselines_layers.py``):
``runs`` (run directory, ``run.json``, checkpoint names, learning curve, atomic writes),
``training_config`` (the one validated config of both frameworks), ``vecnormalize``
(VecNormalize statistics as ``.npz``), ``policies`` (the one registry of policies: named
ones and the SB3 / RLlib models of a run), ``evaluate`` / ``compare`` on top of it, and
``sb3_train`` / ``rllib_train`` (one module per framework) under the ``train`` command.
"""

from __future__ import annotations

from formation_envs.metrics import METRICS, METRICS_DOC

from .policies import load_actor
from .rollout import Rollout, load_rollout, run_episodes

__all__ = [
    "METRICS",
    "METRICS_DOC",
    "Rollout",
    "load_actor",
    "load_rollout",
    "run_episodes",
]
