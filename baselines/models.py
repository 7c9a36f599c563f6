"""Saved models: finding them, loading them, and the actor for a command-line policy spec.

:func:`load_actor` turns a spec — ``expert``, ``random``, ``zero`` or the path of a
saved model (a ``.zip``, a checkpoint, an SB3 or RLlib run directory) — into an actor
of :mod:`formation_envs.actors` (every policy meets the envs through SB3's ``predict``)
and a :class:`PolicyInfo` that result files record. A saved SB3 model runs as a
:class:`formation_envs.actors.ModelPolicy`: per-robot rows as float32, normalised with
the ``VecNormalize`` statistics saved beside it.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_envs.actors import ExpertPolicy, ModelPolicy, RandomPolicy, ZeroPolicy
from formation_envs.config import ScenarioConfig

from .algos import BC_MODEL_ALGO, algo_class, check_algo

#: Name of the file beside a model that describes its training run.
RUN_FILE = "run.json"
#: Name of the VecNormalize statistics beside a model.
VECNORMALIZE_FILE = "vecnormalize.pkl"
#: Name of the final model in a run directory.
MODEL_FILE = "model.zip"


@dataclass
class PolicyInfo:
    """How a policy spec was resolved (stored in result files).

    Attributes:
        spec: What the user gave (``expert``, ``random``, ``zero`` or a path).
        kind: ``expert``, ``random``, ``zero`` or ``model``.
        algo: The training algorithm of a model (``bc`` for behaviour cloning).
        model_path: Absolute path of the model file.
        vecnormalize_path: Absolute path of the VecNormalize statistics used, if any.
        run_dir: The model's run directory, if it has a ``run.json``.
        framework: ``rllib`` for an RLlib model (``None``: stable-baselines3).
        action_mode: The action interface the model was trained with (its run's
            ``action_mode`` override; ``"direct"`` by default), applied when it is
            evaluated (:func:`policy_config`).
        residual_scale: Its ``residual_scale`` (``action_mode="residual"`` only).
    """

    spec: str
    kind: str
    algo: str | None = None
    model_path: str | None = None
    vecnormalize_path: str | None = None
    run_dir: str | None = None
    framework: str | None = None
    action_mode: str = "direct"
    residual_scale: float | None = None

    @property
    def label(self) -> str:
        """A short name for tables and legends."""
        if self.kind != "model":
            return self.kind
        stem = os.path.basename(self.run_dir) if self.run_dir else os.path.splitext(
            os.path.basename(self.model_path or self.spec))[0]
        algo = f"{self.framework}-{self.algo}" if self.framework and self.algo else self.algo
        return f"{algo}:{stem}" if algo else stem

    def to_json(self) -> dict[str, Any]:
        out = {"spec": self.spec, "kind": self.kind, "label": self.label, "algo": self.algo,
               "model_path": self.model_path, "vecnormalize_path": self.vecnormalize_path,
               "run_dir": self.run_dir}
        if self.framework:
            out["framework"] = self.framework
        if self.action_mode != "direct":
            out["action_mode"] = self.action_mode
            out["residual_scale"] = self.residual_scale
        return out


def action_interface(run: dict[str, Any] | None) -> dict[str, Any]:
    """A run's action interface as :class:`PolicyInfo` fields: its ``action_mode`` and
    ``residual_scale`` overrides (``"direct"`` / ``None`` without them or ``run.json``)."""
    overrides = (run or {}).get("overrides") or {}
    mode = overrides.get("action_mode", "direct")
    return {"action_mode": mode,
            "residual_scale": None if mode == "direct" else overrides.get("residual_scale")}


def policy_config(config: ScenarioConfig, info: PolicyInfo) -> ScenarioConfig:
    """``config`` with the action interface of the policy ``info`` describes: a model
    trained with ``action_mode="residual"`` keeps reading its actions as residuals when
    it is evaluated on another config of the same scenario (the task is unchanged)."""
    changes: dict[str, Any] = {"action_mode": info.action_mode}
    if info.residual_scale is not None:
        changes["residual_scale"] = float(info.residual_scale)
    if all(getattr(config, k) == v for k, v in changes.items()):
        return config
    return dataclasses.replace(config, **changes)


def read_run_file(run_dir: str) -> dict[str, Any] | None:
    """The ``run.json`` of a run directory, or ``None`` if absent.

    Raises:
        ValueError: the file exists but is not valid JSON.
    """
    path = os.path.join(run_dir, RUN_FILE)
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"model: cannot read {path} ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"model: {path} is not a run description")
    return data


def find_model(path: str) -> tuple[str, str | None]:
    """``(model_file, run_dir)`` for a model file, a checkpoint or a run directory.

    The run directory is the model's folder, or its parent for a file in
    ``checkpoints/``, when it holds a ``run.json``. RLlib runs and checkpoints
    give their module folder (:func:`baselines.rllib_policy.find_rllib_model`).

    Raises:
        ValueError: no such file, or a directory without ``model.zip``.
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(path) and not os.path.isfile(os.path.join(path, MODEL_FILE)):
        from .rllib_policy import find_rllib_model  # no ray import

        found = find_rllib_model(path)
        if found is not None:
            return found
    if os.path.isdir(path):
        model = os.path.join(path, MODEL_FILE)
        if not os.path.isfile(model):
            raise ValueError(f"model: directory {path} has no {MODEL_FILE} (training not "
                             "finished? pass a checkpoint from its checkpoints/ folder)")
        path = model
    elif not os.path.isfile(path):
        raise ValueError(f"model: no such file {path!r} (policy: expert, random, zero or the "
                         "path of a saved model)")
    folder = os.path.dirname(path)
    for candidate in (folder, os.path.dirname(folder)):
        if os.path.isfile(os.path.join(candidate, RUN_FILE)):
            return path, candidate
    return path, None


def vecnormalize_for(model_path: str) -> str | None:
    """The VecNormalize statistics of a model: ``<stem>_vecnormalize.pkl`` beside it
    (checkpoints), else ``vecnormalize.pkl`` in its folder; ``None`` if neither exists."""
    stem = os.path.splitext(model_path)[0]
    for candidate in (f"{stem}_{VECNORMALIZE_FILE}",
                      os.path.join(os.path.dirname(model_path), VECNORMALIZE_FILE)):
        if os.path.isfile(candidate):
            return candidate
    return None


def load_vecnormalize(path: str, config: ScenarioConfig) -> Any:
    """Saved ``VecNormalize`` statistics, attached to a one-copy env of ``config``, frozen.

    Raises:
        ValueError: unreadable file, or statistics of another observation size.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    venv = FormationSB3VecEnv(config, num_envs=1)
    try:
        vn = VecNormalize.load(path, venv)
    except Exception as exc:  # pickle errors, shape mismatches: all mean "unusable file"
        raise ValueError(f"model: cannot load VecNormalize statistics {path} "
                         f"({type(exc).__name__}: {exc})") from exc
    vn.training = False
    vn.norm_reward = False
    return vn


def load_model(path: str, algo: str, config: ScenarioConfig | None = None) -> Any:
    """Load an SB3 model on the CPU and check it fits ``config``'s spaces.

    Raises:
        ValueError: missing or corrupt file, or a model for other observations.
    """
    if not os.path.isfile(path):
        raise ValueError(f"model: no such file {path!r}")
    cls = algo_class(algo)
    try:
        model = cls.load(path, device="cpu")
    except Exception as exc:  # zipfile, pickle, torch errors: all mean "corrupt or foreign"
        raise ValueError(f"model: cannot load {path} as a {cls.__name__} model "
                         f"({type(exc).__name__}: {exc})") from exc
    if config is not None:
        from formation_envs.observations import ObservationLayout

        size = ObservationLayout.from_config(config).size
        shape = getattr(model.observation_space, "shape", None)
        if shape != (size,):
            raise ValueError(f"model: {path} observes {shape} per robot, but scenario "
                             f"{config.name!r} gives ({size},)")
        if getattr(model.action_space, "shape", None) != (2,):
            raise ValueError(f"model: {path} acts in {model.action_space}, expected 2 per robot")
    return model


def load_actor(spec: str, config: ScenarioConfig, algo: str | None = None,
               deterministic: bool = True) -> tuple[Any, PolicyInfo]:
    """The actor and its description for a command-line policy spec.

    Args:
        spec: ``expert``, ``random``, ``zero``, or the path of a model ``.zip`` /
            a run directory (algorithm from the run's ``run.json``, else ``algo``).
        config: The scenario the actor will run in.
        algo: Algorithm of a model without ``run.json``.
        deterministic: Mean actions for stochastic models.

    Raises:
        ValueError: unknown spec, missing or corrupt model, unknown algorithm.
    """
    simple = {"expert": lambda: ExpertPolicy(config), "random": RandomPolicy,
              "zero": ZeroPolicy}
    if spec in simple:
        return simple[spec](), PolicyInfo(spec=spec, kind=spec)
    model_path, run_dir = find_model(spec)
    if os.path.isdir(model_path):  # only RLlib models are folders
        from .rllib_policy import load_rllib_actor

        return load_rllib_actor(spec, model_path, run_dir, config, algo, deterministic)
    run = read_run_file(run_dir) if run_dir else None
    if run is not None and run.get("algo"):
        run_algo = check_algo(run["algo"])
        if algo is not None and check_algo(algo) not in (run_algo, run.get("model_algo")):
            raise ValueError(f"algo: {algo!r} given, but {run_dir}/{RUN_FILE} says {run_algo!r}")
        algo = run_algo
    if algo is None:
        raise ValueError(f"model: cannot tell the algorithm of {model_path} (no {RUN_FILE} "
                         "beside it); pass --algo")
    algo = check_algo(algo)
    model = load_model(model_path, BC_MODEL_ALGO if algo == "bc" else algo, config)
    vn_path = vecnormalize_for(model_path)
    vn = load_vecnormalize(vn_path, config) if vn_path else None
    dtype = getattr(model.observation_space, "dtype", np.float32)
    info = PolicyInfo(spec=spec, kind="model", algo=algo, model_path=model_path,
                      vecnormalize_path=vn_path, run_dir=run_dir, **action_interface(run))
    return ModelPolicy(model, vn, deterministic=deterministic, obs_dtype=dtype), info
