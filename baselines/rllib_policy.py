"""Compatibility names: RLlib models are loaded by :mod:`baselines.policies`, the one
registry of policies (this module only re-exports its RLlib names, for code written
against the earlier layout; new code imports :mod:`baselines.policies`)."""

from __future__ import annotations

from .policies import (
    ALGORITHM_MODULE_PATH,
    CHECKPOINT_MARKER,
    INSTALL_HINT,
    SHARED_POLICY,
    RLlibPredictor,
    find_rllib_model,
    import_ray,
    is_algorithm_checkpoint,
    is_module_checkpoint,
    load_rllib_actor,
    load_rllib_predictor,
)
from .runs import RLLIB_MODEL_DIR

__all__ = [
    "ALGORITHM_MODULE_PATH",
    "CHECKPOINT_MARKER",
    "INSTALL_HINT",
    "RLLIB_MODEL_DIR",
    "SHARED_POLICY",
    "RLlibPredictor",
    "find_rllib_model",
    "import_ray",
    "is_algorithm_checkpoint",
    "is_module_checkpoint",
    "load_rllib_actor",
    "load_rllib_predictor",
]
