"""Compatibility names: saved models are loaded by :mod:`baselines.policies`, the one
registry of policies (this module only re-exports its names, for code written against
the earlier layout; new code imports :mod:`baselines.policies`)."""

from __future__ import annotations

from .policies import (
    PolicyInfo,
    action_interface,
    find_model,
    load_actor,
    load_model,
    policy_config,
)
from .runs import MODEL_FILE, RUN_FILE, VECNORMALIZE_FILE, read_run_file

__all__ = [
    "MODEL_FILE",
    "RUN_FILE",
    "VECNORMALIZE_FILE",
    "PolicyInfo",
    "action_interface",
    "find_model",
    "load_actor",
    "load_model",
    "policy_config",
    "read_run_file",
]
