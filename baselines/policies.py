"""Actors: every policy the rollout loop can run, behind one interface.

An actor maps the batched float64 observations ``(N, m, D)`` of a
:class:`~formation_envs.sim.FormationSim` to physical controls ``(N, m, 2)``
(v [m/s], omega [rad/s]):

* :class:`ExpertActor` — Algorithm III.1 on the float64 observations, returning
  the controller's physical controls directly (so its rollouts equal
  :func:`formation_envs.simulate` bit for bit, even for control limits that are
  not powers of two or are infinite);
* :class:`RandomActor` — uniform normalised actions, one generator per episode,
  seeded like :func:`formation_envs.simulate`'s random policy;
* :class:`ModelActor` — anything with SB3's ``predict``: per-robot rows
  ``(N m, D)`` as float32, normalised with saved ``VecNormalize`` statistics when
  given, actions in ``[-1, 1]`` scaled by ``config.action_scale``.

:func:`load_actor` builds one from a command-line spec: ``expert``, ``random``,
``zero`` or the path of a saved model (a ``.zip``, or a run directory).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from formation_envs.config import ScenarioConfig
from formation_envs.rollout import RANDOM_POLICY_SEED_OFFSET
from formation_envs.sim import FormationSim

from .algos import BC_MODEL_ALGO, algo_class, check_algo

#: simulate()'s random policy draws from ``default_rng(seed + RANDOM_SEED_OFFSET)``.
RANDOM_SEED_OFFSET = RANDOM_POLICY_SEED_OFFSET
#: Name of the file beside a model that describes its training run.
RUN_FILE = "run.json"
#: Name of the VecNormalize statistics beside a model.
VECNORMALIZE_FILE = "vecnormalize.pkl"
#: Name of the final model in a run directory.
MODEL_FILE = "model.zip"


class Actor(Protocol):
    """What the rollout loop calls."""

    def reset(self, seeds: Sequence[int]) -> None:
        """Start one episode per seed (one per batch row)."""

    def controls(self, sim: FormationSim, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Physical controls ``(N, m, 2)`` for observations ``(N, m, D)`` float64.

        ``active (N,)`` marks episodes still running; rows of finished episodes
        are ignored (a stochastic actor must not draw for them).
        """


class ExpertActor:
    """Algorithm III.1 (with obstacle avoidance), computed by the simulator from observations."""

    def reset(self, seeds: Sequence[int]) -> None:
        """Stateless."""

    def controls(self, sim: FormationSim, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        return sim.expert(obs)


class ZeroActor:
    """Robots that stand still (v = omega = 0)."""

    def reset(self, seeds: Sequence[int]) -> None:
        """Stateless."""

    def controls(self, sim: FormationSim, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        return np.zeros((*obs.shape[:-1], 2))


class RandomActor:
    """Uniform normalised actions in ``[-1, 1]^2`` per robot, one generator per episode.

    Episode seeded ``s`` draws from ``default_rng(s + RANDOM_SEED_OFFSET)``, as
    ``simulate(config, policy="random", seed=s)`` does, so its episodes match.
    """

    def __init__(self) -> None:
        self._rngs: list[np.random.Generator] = []

    def reset(self, seeds: Sequence[int]) -> None:
        self._rngs = [np.random.default_rng(int(s) + RANDOM_SEED_OFFSET) for s in seeds]

    def controls(self, sim: FormationSim, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        scale = sim.config.action_scale
        out = np.zeros((*obs.shape[:-1], 2))
        for i in np.flatnonzero(active):
            out[i] = self._rngs[i].uniform(-1.0, 1.0, size=(*obs.shape[1:-1], 2)) * scale
        return out


class ModelActor:
    """A policy with SB3's ``predict(obs, deterministic=...)`` over per-robot rows.

    Args:
        model: An SB3 model or policy (or :class:`formation_envs.ExpertPolicy`).
        vecnormalize: ``VecNormalize`` whose observation statistics normalise
            the observations first (``None``: raw observations).
        deterministic: Use the mean action.
        obs_dtype: dtype the model sees (float32 for SB3 models).
    """

    def __init__(self, model: Any, vecnormalize: Any = None, deterministic: bool = True,
                 obs_dtype: Any = np.float32) -> None:
        self.model = model
        self.vecnormalize = vecnormalize
        self.deterministic = deterministic
        self.obs_dtype = np.dtype(obs_dtype)

    def reset(self, seeds: Sequence[int]) -> None:
        """Stateless (SB3 models here are feed-forward)."""

    def actions(self, rows: np.ndarray) -> np.ndarray:
        """Normalised actions ``(R, 2)`` for observation rows ``(R, D)`` float64."""
        obs = rows.astype(self.obs_dtype)
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs).astype(self.obs_dtype)
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float64).reshape(rows.shape[0], 2)

    def controls(self, sim: FormationSim, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        n, m, d = obs.shape
        a = self.actions(obs.reshape(n * m, d)).reshape(n, m, 2)
        return np.clip(a, -1.0, 1.0) * sim.config.action_scale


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
    """

    spec: str
    kind: str
    algo: str | None = None
    model_path: str | None = None
    vecnormalize_path: str | None = None
    run_dir: str | None = None
    framework: str | None = None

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
        return out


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
               deterministic: bool = True) -> tuple[Actor, PolicyInfo]:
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
    simple = {"expert": ExpertActor, "random": RandomActor, "zero": ZeroActor}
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
                      vecnormalize_path=vn_path, run_dir=run_dir)
    return ModelActor(model, vn, deterministic=deterministic, obs_dtype=dtype), info
