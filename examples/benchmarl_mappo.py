"""MAPPO / IPPO on a formation task with BenchMARL (TorchRL's multi-agent benchmark library).

BenchMARL ships YAML-configured tasks for its own environments; a new environment comes
in as a custom :class:`benchmarl.environments.common.TaskClass` (what this file defines)
whose ``get_env_fun`` returns a TorchRL env, here
``PettingZooWrapper(formation_envs.parallel_env(scenario, **overrides))``: one agent group
``robot`` of ``m`` robots, continuous actions, the global state for MAPPO's critic, and
the flat ``reward_<term>`` infos, which BenchMARL logs per iteration as
``collection/robot/info/reward_<term>`` (batch means; their sum is
``collection/reward/reward_mean``).

BenchMARL pins ``torchrl<0.12``, so it lives in its own virtual environment (see
docs/clients.md)::

    python -m venv .venv-benchmarl && . .venv-benchmarl/bin/activate
    pip install torch==2.13.0              # the CPU wheel where the index serves one
    pip install -c <(echo torch==2.13.0) -e ".[benchmarl]"
    python examples/benchmarl_mappo.py --algo mappo --scenario triangle --iters 3

Task config keys (``--max-cycles`` and any ``formation_envs`` override in ``config``)
are passed through to :func:`formation_envs.parallel_env`.
"""

from __future__ import annotations

import argparse
import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper

import formation_envs

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig}


def _only(spec: Composite, groups: list[str], key: str) -> Composite | None:
    """``spec`` restricted to ``(group, key)`` entries (``None`` if there are none)."""
    out = spec.clone()
    for group in groups:
        for k in list(out[group].keys()):
            if k != key:
                del out[group][k]
        if out[group].is_empty():
            del out[group]
    if "state" in out:
        del out["state"]
    return None if out.is_empty() else out


class FormationTaskClass(TaskClass):
    """A BenchMARL task for one formation_envs scenario.

    ``config``: ``scenario`` (a name from :func:`formation_envs.scenarios.names`,
    default the enum member's name in lower case) and any
    :func:`formation_envs.parallel_env` override, e.g. ``max_cycles``.
    """

    def _env_kwargs(self) -> dict[str, Any]:
        config = copy.deepcopy(self.config)
        scenario = config.pop("scenario", self.name.lower())
        return {"scenario": scenario, **config}

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        kwargs = self._env_kwargs()
        # not vectorised: BenchMARL batches num_envs copies in a SerialEnv/ParallelEnv
        return lambda: PettingZooWrapper(
            formation_envs.parallel_env(**kwargs), return_state=True, seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False  # rendering needs the `render` extra; training does not

    def max_steps(self, env: EnvBase) -> int:
        kwargs = self._env_kwargs()
        return formation_envs.scenarios.get(kwargs.pop("scenario"), **kwargs).max_cycles

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return _only(env.observation_spec, list(self.group_map(env)), "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _only(env.observation_spec, list(self.group_map(env)), "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return "formation_envs"


class _FormationTaskBase(Task):
    @staticmethod
    def associated_class():
        return FormationTaskClass


#: One BenchMARL task per scenario (``FormationTask.TRIANGLE``, ...); the config is given
#: in ``get_task(config=...)`` (there are no BenchMARL YAML files for these tasks).
FormationTask = _FormationTaskBase(
    "FormationTask", [(n.upper(), None) for n in formation_envs.scenarios.names()], module=__name__)


def make_experiment(
    algo: str = "mappo",
    scenario: str = "triangle",
    iters: int = 3,
    frames_per_batch: int = 600,
    n_envs: int = 2,
    max_cycles: int = 100,
    seed: int = 0,
    save_folder: str | Path | None = None,
) -> Experiment:
    """A small BenchMARL experiment on one scenario (CPU, csv logging only).

    Args:
        algo: ``"mappo"`` (centralised critic on the global state) or ``"ippo"``.
        scenario: A formation_envs scenario name.
        iters: Training iterations (each collects ``frames_per_batch`` env steps).
        frames_per_batch: Env steps per iteration (a multiple of ``n_envs``).
        n_envs: Env copies collected serially.
        max_cycles: Episode length [steps].
        seed: Experiment seed (torch, and the envs).
        save_folder: Where BenchMARL writes its run folder (default: current folder).
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"algo: must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    task = FormationTask[scenario.upper()].get_task(config={"scenario": scenario, "max_cycles": max_cycles})
    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_iters, cfg.max_n_frames = iters, None
    cfg.on_policy_collected_frames_per_batch = frames_per_batch
    cfg.on_policy_n_envs_per_worker = n_envs
    cfg.on_policy_minibatch_size = min(cfg.on_policy_minibatch_size, frames_per_batch)
    cfg.on_policy_n_minibatch_iters = 4
    cfg.lr = 3e-4
    cfg.evaluation, cfg.render = False, False
    cfg.loggers, cfg.create_json = ["csv"], False
    cfg.checkpoint_interval, cfg.checkpoint_at_end = 0, False
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.save_folder = None if save_folder is None else str(save_folder)
    return Experiment(
        task=task,
        algorithm_config=ALGORITHMS[algo].get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=cfg,
    )


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=sorted(ALGORITHMS), default="mappo")
    p.add_argument("--scenario", choices=[m.name.lower() for m in FormationTask], default="triangle")
    p.add_argument("--iters", type=int, default=3)
    p.add_argument("--frames-per-batch", type=int, default=600)
    p.add_argument("--n-envs", type=int, default=2)
    p.add_argument("--max-cycles", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-folder", type=Path, default=None)
    args = p.parse_args(argv)
    if args.save_folder is not None:
        args.save_folder.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    exp = make_experiment(args.algo, args.scenario, args.iters, args.frames_per_batch, args.n_envs,
                          args.max_cycles, args.seed, args.save_folder)
    exp.run()
    print(f"{args.algo} on {args.scenario}: {exp.n_iters_performed} iterations, "
          f"{exp.total_frames} frames; logs in {exp.folder_name}")


if __name__ == "__main__":
    main()
