"""RLlib models behind SB3's ``predict``: load a trained RLModule and hand it to the one rollout loop.

An RLlib run directory (written by ``python -m baselines.train --framework rllib``)
holds its final modules in ``model/`` (a ``MultiRLModule`` checkpoint: one
module ``shared`` for every robot, or ``robot_0 ... robot_{m-1}``, one per
robot) and full Algorithm checkpoints in ``checkpoints/ckpt_<timesteps>/``.
:func:`find_rllib_model` recognises either (and a bare module checkpoint);
:func:`load_rllib_actor` wraps the modules in :class:`RLlibPredictor`, an
object with SB3's ``predict(obs, state=None, episode_start=None,
deterministic=True)`` signature, inside the same
:class:`~formation_envs.actors.ModelPolicy` that runs SB3 models, so an RLlib
policy is evaluated by :func:`baselines.rollout.run_episodes` on the same seeds
as the expert: no second evaluation loop.

Actions are the mean of RLlib's Gaussian head (deterministic) or a sample of it,
in ``[-1, 1]`` (clipped by :class:`~formation_envs.actors.ModelPolicy`, as RLlib's
env runners clip them while training). ``ray`` is imported only when a module
is loaded.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from formation_envs.config import ScenarioConfig

#: Name of the final modules (a MultiRLModule checkpoint) in an RLlib run directory.
RLLIB_MODEL_DIR = "model"
#: The module path inside a full Algorithm checkpoint.
ALGORITHM_MODULE_PATH = os.path.join("learner_group", "learner", "rl_module")
#: The file RLlib writes at the top of an Algorithm checkpoint.
CHECKPOINT_MARKER = "rllib_checkpoint.json"
#: Module id of the policy every robot shares.
SHARED_POLICY = "shared"
#: The one-line hint for a missing ray.
INSTALL_HINT = "pip install 'formation-envs[rllib]'"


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
    from .models import read_run_file

    folder = os.path.abspath(path)
    for _ in range(6):
        run = read_run_file(folder) if os.path.isfile(os.path.join(folder, "run.json")) else None
        if run is not None and run.get("framework") == "rllib":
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
    """

    def __init__(self, modules: Mapping[str, Any], policy_of: Sequence[str],
                 observation_space: Any, action_space: Any) -> None:
        missing = sorted(set(policy_of) - set(modules))
        if missing:
            raise ValueError(f"model: no module {missing[0]!r} (modules: {', '.join(modules)})")
        self.modules = dict(modules)
        self.policy_of = list(policy_of)
        self.observation_space = observation_space
        self.action_space = action_space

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
        if len(set(self.policy_of)) == 1:
            return self._act(self.modules[self.policy_of[0]], obs, deterministic), None
        if obs.shape[0] % self.m:
            raise ValueError(f"observation: {obs.shape[0]} rows is not a multiple of the "
                             f"{self.m} robots the per-robot policies serve")
        grid = obs.reshape(-1, self.m, obs.shape[-1])
        out = np.empty((*grid.shape[:2], 2), dtype=np.float32)
        for i, pid in enumerate(self.policy_of):
            out[:, i] = self._act(self.modules[pid], grid[:, i], deterministic)
        return out.reshape(-1, 2), None


def _policy_of(module_ids: Sequence[str], run: Mapping[str, Any] | None, m: int,
               path: str) -> list[str]:
    """Module id of each robot: from ``run.json``'s ``policy_mapping``, else ``shared`` for
    all or ``robot_i`` for robot ``i``."""
    agents = [f"robot_{i}" for i in range(m)]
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
        ValueError: a corrupt checkpoint, or modules for other observations or
            another number of robots.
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
    return RLlibPredictor(modules, policy_of, first.observation_space, first.action_space)


def load_rllib_actor(spec: str, module_dir: str, run_dir: str | None, config: ScenarioConfig,
                     algo: str | None = None, deterministic: bool = True):
    """``(ModelPolicy, PolicyInfo)`` of an RLlib model (see :func:`baselines.models.load_actor`).

    Raises:
        ValueError: ``algo`` disagrees with the run, or the model cannot be loaded.
    """
    from formation_envs.actors import ModelPolicy

    from .models import PolicyInfo, action_interface, read_run_file

    run = read_run_file(run_dir) if run_dir else None
    run_algo = str((run or {}).get("algo") or "ppo").lower()
    if algo is not None and str(algo).lower() != run_algo:
        raise ValueError(f"algo: {algo!r} given, but the RLlib model {module_dir} is {run_algo!r}")
    predictor = load_rllib_predictor(module_dir, config, run)
    info = PolicyInfo(spec=spec, kind="model", algo=run_algo, model_path=module_dir,
                      run_dir=run_dir, framework="rllib", **action_interface(run))
    actor = ModelPolicy(predictor, None, deterministic=deterministic,
                       obs_dtype=predictor.observation_space.dtype)
    return actor, info
