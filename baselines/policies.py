"""The one registry of policies: what ``--policy`` / ``--run`` name, and the trained models
of a run directory, turned into actors of :mod:`formation_envs.actors`.

A policy spec is one of :data:`NAMED_POLICIES` (``expert``: Algorithm III.1, ``random``,
``zero``) or the path of a trained model (:data:`MODEL_KINDS`):

* ``sb3``: an SB3 model ``.zip``, a checkpoint ``checkpoints/ckpt_<t>.zip`` or an SB3 run
  directory (its ``model.zip``); it runs as a :class:`formation_envs.actors.ModelPolicy`
  (per-robot rows as float32), normalised with the ``VecNormalize`` statistics saved beside
  it (:mod:`baselines.vecnormalize`);
* ``rllib``: an RLlib run directory (its ``model/``), an Algorithm checkpoint
  ``checkpoints/ckpt_<t>/`` or a MultiRLModule checkpoint folder; the modules are wrapped
  in :class:`RLlibPredictor`, an object with SB3's ``predict``, inside the same
  ``ModelPolicy``, so an RLlib policy runs through the same rollout loop on the same seeds.

:func:`load_actor` gives the actor and a :class:`PolicyInfo` that result files record.
torch, stable-baselines3 and ray are imported only when a model is loaded.

Security: an SB3 ``model.zip`` and RLlib's checkpoints unpickle parts of themselves when
loaded, which can run code: load only run directories you trust. What this package
writes itself (``run.json``, CSV, ``.npz``) runs no code when it is read.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_envs.actors import ExpertPolicy, ModelPolicy, RandomPolicy, ZeroPolicy
from formation_envs.atomic import load_npz, save_npz_atomic
from formation_envs.config import ScenarioConfig, with_overrides

from .algos import BC_MODEL_ALGO, algo_class, check_algo
from .runs import (
    MODEL_FILE,
    RLLIB_FILTER_FILE,
    RLLIB_MODEL_DIR,
    RUN_FILE,
    framework_of_run,
    read_run_file,
)
from .vecnormalize import find_statistics, load_vecnormalize

#: The policies a spec names (no file): ``name -> factory(config) -> actor``.
NAMED_POLICIES: dict[str, Callable[[ScenarioConfig], Any]] = {
    "expert": ExpertPolicy,
    "random": lambda config: RandomPolicy(),
    "zero": lambda config: ZeroPolicy(),
}
#: Kinds of trained models a path may hold (``PolicyInfo.framework``: ``None`` for SB3).
MODEL_KINDS = ("sb3", "rllib")

#: The module path inside a full RLlib Algorithm checkpoint.
ALGORITHM_MODULE_PATH = os.path.join("learner_group", "learner", "rl_module")
#: The file RLlib writes at the top of an Algorithm checkpoint.
CHECKPOINT_MARKER = "rllib_checkpoint.json"
#: Module id of the RLlib policy every robot shares.
SHARED_POLICY = "shared"
#: The one-line hint for a missing ray.
INSTALL_HINT = "pip install 'formation-envs[rllib]'"


def is_named(spec: str) -> bool:
    """Whether ``spec`` names a policy of :data:`NAMED_POLICIES` (not a path)."""
    return spec in NAMED_POLICIES


def agent_ids(m: int) -> list[str]:
    """The ParallelEnv's agent names (RLlib's agents)."""
    return [f"robot_{i}" for i in range(m)]


def _portable(path: str | None) -> str | None:
    """``path`` relative to the working directory when it lies below it, else as it is."""
    if path is None or not os.path.isabs(path):
        return path
    rel = os.path.relpath(path)
    return path if rel == ".." or rel.startswith(".." + os.sep) else rel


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
        residual_scale: Its ``residual_scale`` (the modes other than ``"direct"`` only).
        observation: Its observation slots (the run's ``observation`` overrides among
            :data:`OBSERVATION_INTERFACE`; ``None`` without them), applied when it is
            evaluated (:func:`policy_config`): a model trained with padded slots keeps
            them on another scenario.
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
    observation: dict[str, Any] | None = None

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
        """The policy as result files store it (paths below the working directory are
        written relative to it, so committed results do not name this machine's folders)."""
        out = {"spec": self.spec, "kind": self.kind, "label": self.label, "algo": self.algo,
               "model_path": _portable(self.model_path),
               "vecnormalize_path": _portable(self.vecnormalize_path),
               "run_dir": _portable(self.run_dir)}
        if self.framework:
            out["framework"] = self.framework
        if self.action_mode != "direct":
            out["action_mode"] = self.action_mode
            out["residual_scale"] = self.residual_scale
        if self.observation:
            out["observation"] = dict(self.observation)
        return out


#: The observation settings that fix a model's input layout (slot counts and the mask).
OBSERVATION_INTERFACE: tuple[str, ...] = ("n_neighbors", "neighbor_mask", "n_obstacles")


def policy_interface(run: dict[str, Any] | None) -> dict[str, Any]:
    """A run's interface as :class:`PolicyInfo` fields: its ``action_mode`` and
    ``residual_scale`` overrides (``"direct"`` / ``None`` without them or ``run.json``) and
    its observation slots (:data:`OBSERVATION_INTERFACE`)."""
    overrides = (run or {}).get("overrides") or {}
    mode = overrides.get("action_mode", "direct")
    observation = {k: v for k, v in (overrides.get("observation") or {}).items()
                   if k in OBSERVATION_INTERFACE}
    return {"action_mode": mode,
            "residual_scale": None if mode == "direct" else overrides.get("residual_scale"),
            "observation": observation or None}


def _with_observation(config: ScenarioConfig, observation: dict[str, Any] | None
                      ) -> ScenarioConfig:
    """``config`` with the observation slots ``observation`` (unchanged without them)."""
    if not observation or all(getattr(config.observation, k) == v
                              for k, v in observation.items()):
        return config
    try:
        return with_overrides(config, observation=observation)
    except ValueError as exc:
        raise ValueError(f"model: it observes with {observation}, which scenario "
                         f"{config.name!r} cannot give: {exc}") from exc


def policy_config(config: ScenarioConfig, info: PolicyInfo) -> ScenarioConfig:
    """``config`` with the interface of the policy ``info`` describes: a model trained with
    ``action_mode="residual"`` (or ``"increment"``, ``"lowpass"``) keeps reading its actions
    so when it is evaluated on another config of the same scenario (the task is unchanged),
    and a model trained with other observation slots (padded ones, say) keeps them."""
    config = _with_observation(config, info.observation)
    changes: dict[str, Any] = {"action_mode": info.action_mode}
    if info.residual_scale is not None:
        changes["residual_scale"] = float(info.residual_scale)
    if all(getattr(config, k) == v for k, v in changes.items()):
        return config
    return dataclasses.replace(config, **changes)


# -- models on disk: finding them; SB3 models ---------------------------------------------


def find_model(path: str) -> tuple[str, str | None]:
    """``(model_file, run_dir)`` for a model file, a checkpoint or a run directory.

    The run directory is the model's folder, or its parent for a file in
    ``checkpoints/``, when it holds a ``run.json``. RLlib runs and checkpoints
    give their module folder (:func:`find_rllib_model`), so the model of a folder is
    an RLlib model (:func:`model_kind`).

    Raises:
        ValueError: no such file, or a directory without ``model.zip``.
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(path) and not os.path.isfile(os.path.join(path, MODEL_FILE)):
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
        raise ValueError(f"model: no such file {path!r} (policy: {', '.join(NAMED_POLICIES)} "
                         "or the path of a saved model)")
    folder = os.path.dirname(path)
    for candidate in (folder, os.path.dirname(folder)):
        if os.path.isfile(os.path.join(candidate, RUN_FILE)):
            return path, candidate
    return path, None


def model_kind(model_path: str) -> str:
    """``rllib`` for a module folder (what :func:`find_model` gives for RLlib), else ``sb3``."""
    return "rllib" if os.path.isdir(model_path) else "sb3"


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


# -- RLlib models ----------------------------------------------------------------------------


def import_ray() -> Any:
    """``ray`` with RLlib, or an ``ImportError`` that says how to install it.

    Raises:
        ImportError: ray or ray.rllib cannot be imported (the message names the
            extra to install and the original error).
    """
    try:
        import ray
        import ray.rllib
    except ImportError as exc:
        raise ImportError(f"framework rllib: needs ray[rllib]: {INSTALL_HINT} ({exc})") from exc
    return ray


def _metadata(path: str) -> dict[str, Any]:
    """The ``metadata.json`` every RLlib checkpoint folder has (``{}`` if none)."""
    try:
        with open(os.path.join(path, "metadata.json"), encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def is_module_checkpoint(path: str) -> bool:
    """Whether ``path`` is an RLModule / MultiRLModule checkpoint folder."""
    return _metadata(path).get("state_file") == "module_state"


def is_algorithm_checkpoint(path: str) -> bool:
    """Whether ``path`` is a full Algorithm checkpoint (``Algorithm.save_to_path``)."""
    return os.path.isfile(os.path.join(path, CHECKPOINT_MARKER)) and \
        os.path.isdir(os.path.join(path, "learner_group"))


def _run_dir_of(path: str) -> str | None:
    """The nearest folder at or above ``path`` (up to 5 levels) that holds a ``run.json``
    of an RLlib run."""
    folder = os.path.abspath(path)
    for _ in range(6):
        run = read_run_file(folder) if os.path.isfile(os.path.join(folder, RUN_FILE)) else None
        if run is not None and framework_of_run(run) == "rllib":
            return folder
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    return None


def find_rllib_model(path: str) -> tuple[str, str | None] | None:
    """``(module_dir, run_dir)`` when ``path`` is an RLlib run, algorithm checkpoint or
    module checkpoint; ``None`` when it is none of these (e.g. an SB3 run).

    Args:
        path: A run directory (its ``model/``), a checkpoint
            ``checkpoints/ckpt_<t>/`` or a MultiRLModule checkpoint folder.

    Raises:
        ValueError: an RLlib run directory without its final ``model/``.
    """
    path = os.path.abspath(os.fspath(path))
    if not os.path.isdir(path):
        return None
    run_dir = _run_dir_of(path)
    if run_dir == path:  # the run directory itself
        module = os.path.join(path, RLLIB_MODEL_DIR)
        if not is_module_checkpoint(module):
            raise ValueError(f"model: RLlib run {path} has no {RLLIB_MODEL_DIR}/ (training not "
                             "finished? pass a checkpoint from its checkpoints/ folder)")
        return module, run_dir
    if is_algorithm_checkpoint(path):
        return os.path.join(path, ALGORITHM_MODULE_PATH), run_dir
    if is_module_checkpoint(path):
        return path, run_dir
    return None


#: The ``format`` tag of an RLlib observation filter file (:data:`RLLIB_FILTER_FILE`).
RLLIB_FILTER_FORMAT = "formation-envs/rllib-observation-filter/1"
#: Where an Algorithm checkpoint keeps its ``MeanStdFilter`` connector's state (a pickle).
FILTER_STATE_PATH = os.path.join("env_runner", "env_to_module_connector", "MeanStdFilter",
                                 "state.pkl")


@dataclass(frozen=True)
class ObservationFilter:
    """RLlib's ``MeanStdFilter`` connector with its statistics frozen, one row per robot.

    Robot ``i``'s observation ``x`` reaches its module as
    ``clip((x - mean_i) / (std_i + epsilon), -clip, clip)`` (the connector's arithmetic:
    ``std`` in float32, the result in the observation's dtype). Stored in a run's
    ``model/observation_filter.npz`` (runs no code when read); an Algorithm checkpoint
    holds the same statistics as RLlib's pickled connector state.

    Attributes:
        agents: Agent id of each row (``robot_0 ... robot_{m-1}``).
        mean: ``(m, D)`` running means, float64 [observation units].
        std: ``(m, D)`` running standard deviations, float32 [observation units].
        clip: The output bound (``None``: no clip).
        epsilon: Added to ``std`` (RLlib's ``SMALL_NUMBER``).
    """

    agents: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray
    clip: float | None
    epsilon: float = 1e-6

    def apply(self, grid: np.ndarray) -> np.ndarray:
        """``(N, m, D)`` observations of ``N`` scenario copies, filtered (same dtype)."""
        out = (grid - self.mean) / (self.std + self.epsilon)
        if self.clip:
            out = np.clip(out, -self.clip, self.clip)
        return out.astype(grid.dtype)

    @classmethod
    def from_connector_state(cls, state: Mapping[str, Any]) -> ObservationFilter:
        """From a ``MeanStdFilter`` connector's ``get_state()`` (``agent -> stats``).

        Raises:
            ValueError: a state this class cannot represent (no centring or scaling, a
                nested observation space).
        """
        from ray.rllib.utils.filter import RunningStat
        from ray.rllib.utils.numpy import SMALL_NUMBER

        agents = sorted(state, key=lambda a: int(str(a).rsplit("_", 1)[-1]))
        means, stds, clips = [], [], set()
        for agent in agents:
            entry = state[agent]
            if not (entry["de_mean_to_zero"] and entry["de_std_to_one"]) \
                    or len(entry["running_stats"]) != 1:
                raise ValueError(f"observation filter: {agent}: only a flat MeanStdFilter that "
                                 "centres and scales is supported")
            stat = RunningStat.from_state(entry["running_stats"][0])
            means.append(np.asarray(stat.mean, dtype=np.float64))
            stds.append(np.asarray(stat.std, dtype=np.float32))
            clips.add(entry["clip_by_value"])
        clip = clips.pop() if len(clips) == 1 else None
        return cls(tuple(str(a) for a in agents), np.stack(means), np.stack(stds),
                   None if clip is None else float(clip), float(SMALL_NUMBER))

    def save(self, path: str) -> None:
        """Write the ``.npz`` (atomically)."""
        save_npz_atomic(path, {"agents": np.array(self.agents), "mean": self.mean,
                               "std": self.std, "clip": np.array(self.clip or 0.0),
                               "epsilon": np.array(self.epsilon)}, RLLIB_FILTER_FORMAT)

    @classmethod
    def load(cls, path: str) -> ObservationFilter:
        """Read an ``.npz`` written by :meth:`save`.

        Raises:
            ValueError: a missing, corrupt or foreign file, or inconsistent arrays.
        """
        arrays = load_npz(path, RLLIB_FILTER_FORMAT, "observation filter")
        try:
            agents = tuple(str(a) for a in arrays["agents"])
            mean, std = np.asarray(arrays["mean"], np.float64), np.asarray(arrays["std"])
            clip, eps = float(arrays["clip"]), float(arrays["epsilon"])
        except KeyError as exc:
            raise ValueError(f"observation filter file {path!r}: no {exc.args[0]!r} entry") \
                from exc
        if mean.ndim != 2 or mean.shape != std.shape or mean.shape[0] != len(agents):
            raise ValueError(f"observation filter file {path!r}: mean {mean.shape} and std "
                             f"{std.shape} do not fit {len(agents)} agents")
        return cls(agents, mean, std.astype(np.float32), clip or None, eps)


def observation_filter_of(module_dir: str) -> ObservationFilter | None:
    """The observation filter an RLlib model was trained behind, if any: ``module_dir``'s
    :data:`RLLIB_FILTER_FILE`, or for the modules of an Algorithm checkpoint its
    connector state (RLlib's pickle: load only checkpoints you trust)."""
    own = os.path.join(module_dir, RLLIB_FILTER_FILE)
    if os.path.isfile(own):
        return ObservationFilter.load(own)
    root = os.path.normpath(module_dir)
    suffix = os.path.normpath(ALGORITHM_MODULE_PATH)
    if root.endswith(os.sep + suffix):
        state_file = os.path.join(root[: -len(suffix)], FILTER_STATE_PATH)
        if os.path.isfile(state_file):
            import pickle

            try:
                with open(state_file, "rb") as fh:
                    state = pickle.load(fh)
            except Exception as exc:  # any unpickling error means "unusable file"
                raise ValueError(f"observation filter: cannot load {state_file} "
                                 f"({type(exc).__name__}: {exc})") from exc
            return ObservationFilter.from_connector_state(state)
    return None


class RLlibPredictor:
    """RLlib RLModules with SB3's ``predict`` over per-robot observation rows.

    Rows come in the order of :class:`~formation_envs.actors.ModelPolicy`:
    ``(N m, D)``, scenario copy major, robot minor; robot ``i`` is run by module
    ``policy_of[i]``.

    Args:
        modules: ``module_id -> RLModule`` (torch).
        policy_of: Module id of each robot ``robot_0 ... robot_{m-1}``.
        observation_space: The per-robot observation space (its dtype is what
            the modules see).
        action_space: The per-robot action space.
        observation_filter: The filter the modules were trained behind (``None``: the
            observations reach them as they are).
    """

    def __init__(self, modules: Mapping[str, Any], policy_of: Sequence[str],
                 observation_space: Any, action_space: Any,
                 observation_filter: ObservationFilter | None = None) -> None:
        missing = sorted(set(policy_of) - set(modules))
        if missing:
            raise ValueError(f"model: no module {missing[0]!r} (modules: {', '.join(modules)})")
        self.modules = dict(modules)
        self.policy_of = list(policy_of)
        self.observation_space = observation_space
        self.action_space = action_space
        if observation_filter is not None and len(observation_filter.agents) != len(policy_of):
            raise ValueError(f"model: its observation filter serves "
                             f"{len(observation_filter.agents)} robots, the scenario has "
                             f"{len(policy_of)}")
        self.observation_filter = observation_filter

    @property
    def m(self) -> int:
        """Robots per scenario copy."""
        return len(self.policy_of)

    def _act(self, module: Any, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        import torch

        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs)})
            dist = module.get_inference_action_dist_cls().from_logits(out["action_dist_inputs"])
            if deterministic:
                dist = dist.to_deterministic()
            return dist.sample().cpu().numpy()

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Actions ``(R, 2)`` in ``[-1, 1]`` (unclipped) for observation rows ``(R, D)``.

        Args:
            observation: ``(R, D)`` rows with ``R`` a multiple of the robot count.
            state: Unused (the modules are feed-forward).
            episode_start: Unused.
            deterministic: The mean action instead of a sample.

        Returns:
            ``(actions, None)``, as SB3.
        """
        obs = np.asarray(observation, dtype=self.observation_space.dtype)
        if obs.ndim == 1:
            obs = obs[None]
        shared = len(set(self.policy_of)) == 1
        if self.observation_filter is None and shared:  # any number of rows
            return self._act(self.modules[self.policy_of[0]], obs, deterministic), None
        if obs.shape[0] % self.m:
            raise ValueError(f"observation: {obs.shape[0]} rows is not a multiple of the "
                             f"{self.m} robots the model serves")
        grid = obs.reshape(-1, self.m, obs.shape[-1])
        if self.observation_filter is not None:
            grid = self.observation_filter.apply(grid)
        if shared:
            flat = grid.reshape(-1, obs.shape[-1])
            return self._act(self.modules[self.policy_of[0]], flat, deterministic), None
        out = np.empty((*grid.shape[:2], 2), dtype=np.float32)
        for i, pid in enumerate(self.policy_of):
            out[:, i] = self._act(self.modules[pid], grid[:, i], deterministic)
        return out.reshape(-1, 2), None


def _policy_of(module_ids: Sequence[str], run: Mapping[str, Any] | None, m: int,
               path: str) -> list[str]:
    """Module id of each robot: from ``run.json``'s ``policy_mapping``, else ``shared`` for
    all or ``robot_i`` for robot ``i``."""
    agents = agent_ids(m)
    mapping = (run or {}).get("policy_mapping")
    if isinstance(mapping, dict) and mapping:
        if sorted(mapping) != sorted(agents):
            raise ValueError(f"model: {path} was trained for robots {sorted(mapping)}, but the "
                             f"scenario has {m} robots")
        return [str(mapping[a]) for a in agents]
    if list(module_ids) == [SHARED_POLICY]:
        return [SHARED_POLICY] * m
    if sorted(module_ids) == sorted(agents):
        return agents
    raise ValueError(f"model: cannot tell which of the modules {sorted(module_ids)} in {path} "
                     f"drives which of the {m} robots")


def load_rllib_predictor(module_dir: str, config: ScenarioConfig,
                         run: Mapping[str, Any] | None = None) -> RLlibPredictor:
    """Load a MultiRLModule checkpoint on the CPU and check it fits ``config``.

    Raises:
        ImportError: ray is not installed (with the install hint).
        ValueError: a corrupt checkpoint, modules for other observations or another
            number of robots, or a run that trained behind an observation filter
            (``run.json``'s ``obs_filter``) whose filter file is missing.
    """
    import_ray()
    from ray.rllib.core.rl_module.rl_module import RLModule

    from formation_envs.observations import ObservationLayout

    rllib_log = logging.getLogger("ray.rllib")
    level = rllib_log.level
    rllib_log.setLevel(logging.ERROR)  # RLlib warns about its own deprecated constructor
    try:
        multi = RLModule.from_checkpoint(module_dir)
        modules = {pid: multi[pid] for pid in multi.keys()}  # noqa: SIM118 (no __iter__)
    except Exception as exc:  # pickle, torch, missing files: all mean "unusable checkpoint"
        raise ValueError(f"model: cannot load the RLlib modules in {module_dir} "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())[:300]})") from exc
    finally:
        rllib_log.setLevel(level)
    for module in modules.values():
        module.eval()
    policy_of = _policy_of(list(modules), run, config.m, module_dir)
    size = ObservationLayout.from_config(config).size
    first = modules[policy_of[0]]
    for pid in set(policy_of):
        shape = getattr(modules[pid].observation_space, "shape", None)
        if shape != (size,):
            raise ValueError(f"model: {module_dir} observes {shape} per robot, but scenario "
                             f"{config.name!r} gives ({size},)")
        if getattr(modules[pid].action_space, "shape", None) != (2,):
            raise ValueError(f"model: {module_dir} acts in {modules[pid].action_space}, "
                             "expected 2 per robot")
    observation_filter = observation_filter_of(module_dir)
    if observation_filter is None and (run or {}).get("obs_filter"):
        raise ValueError(f"model: the run of {module_dir} trained behind an observation filter "
                         f"(run.json: obs_filter true), but {RLLIB_FILTER_FILE} is missing "
                         "there; without it the policy sees unnormalised observations")
    if observation_filter is not None and observation_filter.mean.shape[1] != size:
        raise ValueError(f"model: the observation filter of {module_dir} has "
                         f"{observation_filter.mean.shape[1]} entries per robot, the scenario "
                         f"gives {size}")
    return RLlibPredictor(modules, policy_of, first.observation_space, first.action_space,
                          observation_filter)


def load_rllib_actor(spec: str, module_dir: str, run_dir: str | None, config: ScenarioConfig,
                     algo: str | None = None,
                     deterministic: bool = True) -> tuple[Any, PolicyInfo]:
    """``(ModelPolicy, PolicyInfo)`` of an RLlib model (see :func:`load_actor`).

    Raises:
        ValueError: ``algo`` disagrees with the run, or the model cannot be loaded.
    """
    run = read_run_file(run_dir) if run_dir else None
    run_algo = str((run or {}).get("algo") or "ppo").lower()
    if algo is not None and str(algo).lower() != run_algo:
        raise ValueError(f"algo: {algo!r} given, but the RLlib model {module_dir} is {run_algo!r}")
    interface = policy_interface(run)
    config = _with_observation(config, interface["observation"])
    predictor = load_rllib_predictor(module_dir, config, run)
    info = PolicyInfo(spec=spec, kind="model", algo=run_algo, model_path=module_dir,
                      run_dir=run_dir, framework="rllib", **interface)
    actor = ModelPolicy(predictor, None, deterministic=deterministic,
                       obs_dtype=predictor.observation_space.dtype)
    return actor, info


# -- the registry ---------------------------------------------------------------------------


def load_sb3_actor(spec: str, model_path: str, run_dir: str | None, config: ScenarioConfig,
                   algo: str | None = None,
                   deterministic: bool = True) -> tuple[Any, PolicyInfo]:
    """``(ModelPolicy, PolicyInfo)`` of an SB3 model (see :func:`load_actor`): the algorithm
    from the run's ``run.json`` (else ``algo``), the VecNormalize statistics from beside it.

    Raises:
        ValueError: ``algo`` disagrees with the run or is unknown, or the model or its
            statistics cannot be loaded.
    """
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
    interface = policy_interface(run)
    config = _with_observation(config, interface["observation"])
    model = load_model(model_path, BC_MODEL_ALGO if algo == "bc" else algo, config)
    vn_path = find_statistics(model_path)
    vn = None
    if vn_path is not None:
        from formation_envs.envs.sb3 import FormationSB3VecEnv

        vn = load_vecnormalize(vn_path, FormationSB3VecEnv(config, num_envs=1))
        vn.norm_reward = False  # evaluation reads the environment's own rewards
    dtype = getattr(model.observation_space, "dtype", np.float32)
    info = PolicyInfo(spec=spec, kind="model", algo=algo, model_path=model_path,
                      vecnormalize_path=vn_path, run_dir=run_dir, **interface)
    return ModelPolicy(model, vn, deterministic=deterministic, obs_dtype=dtype), info


#: The loader of each model kind: ``(spec, model path, run dir, config, algo,
#: deterministic) -> (actor, PolicyInfo)``.
MODEL_LOADERS: dict[str, Callable[..., tuple[Any, PolicyInfo]]] = {
    "sb3": load_sb3_actor,
    "rllib": load_rllib_actor,
}


def load_actor(spec: str, config: ScenarioConfig, algo: str | None = None,
               deterministic: bool = True) -> tuple[Any, PolicyInfo]:
    """The actor and its description for a policy spec (module docstring).

    Args:
        spec: A name of :data:`NAMED_POLICIES`, or the path of a model ``.zip``, a
            checkpoint or a run directory (SB3 or RLlib).
        config: The scenario the actor will run in.
        algo: Algorithm of an SB3 model without ``run.json``.
        deterministic: Mean actions for stochastic models.

    Raises:
        ImportError: an RLlib model without ray installed (with the install hint).
        ValueError: unknown spec, missing or corrupt model, unknown algorithm.
    """
    if is_named(spec):
        return NAMED_POLICIES[spec](config), PolicyInfo(spec=spec, kind=spec)
    model_path, run_dir = find_model(spec)
    return MODEL_LOADERS[model_kind(model_path)](spec, model_path, run_dir, config, algo,
                                                 deterministic)
