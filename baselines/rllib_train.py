"""``python -m baselines.train --framework rllib``: multi-agent PPO with RLlib on the ParallelEnv.

Examples::

    python -m baselines.train --framework rllib --algo ppo --scenario triangle \\
        --num-env-runners 2 --max-minutes 30 --run-dir runs/rllib_ppo_triangle
    python -m baselines.train --run-dir runs/rllib_ppo_triangle --resume --timesteps 6000000
    python -m baselines.train --framework rllib -o policies=per_robot --hp lr=1e-4
    RAY_ADDRESS=auto python -m baselines.train --framework rllib --num-env-runners 32

Every robot of the PettingZoo ParallelEnv (wrapped in RLlib's
``ParallelPettingZooEnv``) is an agent. ``policies: shared`` (the default)
trains one module ``shared`` that every robot uses (parameter sharing, as the
SB3 path); ``policies: per_robot`` trains one module per robot
(``robot_0 ... robot_{m-1}``). The config is ``baselines/configs/rllib/ppo.yaml``
(or ``--config FILE``), overridden by ``--hp`` (``PPOConfig.training`` keywords),
``-o`` and ``--set`` as for SB3; ``timesteps`` counts robot-steps, as the SB3
configs do (one env step of an m-robot scenario is m timesteps).

The run directory, ``run.json`` (which records ``framework: rllib``), resume, the config
and the learning curve are the run layer's, shared with SB3 (:mod:`baselines.runs`,
:mod:`baselines.training_config`); the trained modules are loaded for evaluation by
:mod:`baselines.policies`. RLlib's own folders in a run directory::

    model/                       the final modules (a MultiRLModule checkpoint; evaluate loads it)
    checkpoints/ckpt_<t>/        the last K full Algorithm checkpoints (--resume continues one)

Every checkpoint and ``model/`` is written into a temporary folder beside its
target and renamed into place, so a checkpoint folder that exists is complete.
Both are RLlib's own format, which unpickles when loaded (``--resume`` reads every
``.pkl`` of the checkpoint first): load only run directories you trust.

Ray: without ``RAY_ADDRESS`` a local Ray instance is started with this
machine's CPUs (each env runner takes one). To run the same command on a
cluster, start Ray there (``ray start --head`` on the head node, ``ray start
--address=HEAD:6379`` on the others, with this package installed on every node)
and set ``RAY_ADDRESS`` (``auto`` on a cluster node, or ``ray://HEAD:10001``);
the command then connects with ``ray.init(address=$RAY_ADDRESS)`` and refuses
more env runners than the cluster has CPUs. Learning happens in this process
(``num_learners: 0``).
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import math
import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from formation_envs.validation import integer

from .overrides import json_safe, make_config
from .policies import (
    ALGORITHM_MODULE_PATH,
    SHARED_POLICY,
    agent_ids,
    import_ray,
    is_algorithm_checkpoint,
    observation_filter_of,
)
from .runs import (
    CURVE_FILE,
    RLLIB_FILTER_FILE,
    RLLIB_MODEL_DIR,
    TB_DIR,
    LearningCurve,
    Run,
    atomic_dir,
    checkpoint_path,
    next_due,
    truncate_curve,
)
from .runs import list_checkpoints as _list
from .training_config import config_path as _config_path
from .training_config import dump
from .training_config import load_config as _load_config

FRAMEWORK = "rllib"
#: Name of the registered env creator.
ENV_NAME = "formation_envs_parallel"
#: ``PPOConfig.training`` keywords the config may not set (owned by this module, or RLlib's
#: old API stack).
_RESERVED_HP = frozenset({"self", "kwargs", "model", "learner_class", "learner_connector",
                          "add_default_connectors_to_learner_pipeline", "learner_config_dict",
                          "lr_schedule", "entropy_coeff_schedule", "vf_share_layers",
                          "num_aggregator_actors_per_learner",
                          "max_requests_in_flight_per_aggregator_actor", "num_sgd_iter",
                          "max_requests_in_flight_per_sampler_worker", "train_batch_size"})

Log = Callable[[str], None]


def config_path(algo: str = "ppo") -> str:
    """The shipped RLlib config of ``algo`` (``baselines/configs/rllib/<algo>.yaml``)."""
    return _config_path(algo, FRAMEWORK)


def load_config(path: str) -> dict[str, Any]:
    """Read and validate an RLlib config file (:mod:`baselines.training_config`)."""
    return _load_config(path, FRAMEWORK)


# -- the environment and the algorithm --------------------------------------------------------


def make_env(env_config: Mapping[str, Any]) -> Any:
    """RLlib's env creator: ``ParallelPettingZooEnv(formation_envs.parallel_env(...))``.

    ``env_config``: ``scenario`` (name), ``overrides`` (nested config overrides) and
    ``reward_scale`` (rewards are multiplied by it; 1: unchanged).
    """
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import formation_envs

    config = make_config(env_config["scenario"], env_config.get("overrides") or {})
    env = ParallelPettingZooEnv(formation_envs.parallel_env(config))
    scale = float(env_config.get("reward_scale", 1.0))
    if scale != 1.0:
        step = env.step

        def scaled_step(actions: Mapping[str, Any]):
            obs, rew, term, trunc, info = step(actions)
            return obs, {a: r * scale for a, r in rew.items()}, term, trunc, info

        env.step = scaled_step
    return env


def policy_mapping(cfg: Mapping[str, Any], m: int) -> dict[str, str]:
    """``agent -> module id``: ``shared`` for every robot, or each robot its own."""
    if cfg["policies"] == "shared":
        return dict.fromkeys(agent_ids(m), SHARED_POLICY)
    return {a: a for a in agent_ids(m)}


def _shared_policy(agent_id: Any, *args: Any, **kwargs: Any) -> str:
    return SHARED_POLICY


def _own_policy(agent_id: Any, *args: Any, **kwargs: Any) -> str:
    return str(agent_id)


def _check_keys(section: str, given: Mapping[str, Any], allowed: set[str], what: str) -> None:
    bad = sorted(set(given) - allowed)
    if bad:
        raise ValueError(f"{section}.{bad[0]}: unknown for {what} "
                         f"(allowed: {', '.join(sorted(allowed))})")


def hyperparam_keys() -> set[str]:
    """Keywords of ``PPOConfig.training`` (and ``AlgorithmConfig.training``) a config may set."""
    from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
    from ray.rllib.algorithms.ppo import PPOConfig

    keys = set(inspect.signature(PPOConfig.training).parameters)
    keys |= set(inspect.signature(AlgorithmConfig.training).parameters)
    return keys - _RESERVED_HP


def ppo_config(cfg: Mapping[str, Any], num_env_runners: int, seed: int, verbose: int = 0):
    """The ``PPOConfig`` of a run.

    Raises:
        ValueError: an unknown ``hyperparams`` or ``model`` key.
    """
    import dataclasses

    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    from .algos import yaml_number

    hp = {k: yaml_number(v) for k, v in cfg["hyperparams"].items()}
    _check_keys("hyperparams", hp, hyperparam_keys(), "PPOConfig.training")
    fields = {f.name for f in dataclasses.fields(DefaultModelConfig)}
    _check_keys("model", cfg["model"], fields, "RLlib's DefaultModelConfig")
    m = make_config(cfg["scenario"], cfg["env"]).m
    mapping = policy_mapping(cfg, m)
    modules = sorted(set(mapping.values()))
    register_env(ENV_NAME, make_env)
    env_config = {"scenario": cfg["scenario"], "overrides": json_safe(cfg["env"]),
                  "reward_scale": cfg["reward_scale"]}
    model = DefaultModelConfig(**{k: yaml_number(v) for k, v in cfg["model"].items()})
    spec = MultiRLModuleSpec(rl_module_specs={pid: RLModuleSpec(model_config=model)
                                              for pid in modules})
    config = (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=num_env_runners,
                     num_envs_per_env_runner=cfg["num_envs_per_env_runner"],
                     num_cpus_per_env_runner=1, **_observation_filter(cfg))
        .learners(num_learners=0)
        .multi_agent(policies=set(modules),
                     policy_mapping_fn=_shared_policy if modules == [SHARED_POLICY]
                     else _own_policy)
        .rl_module(rl_module_spec=spec)
        .debugging(seed=seed, log_level="INFO" if verbose > 1 else "ERROR")
    )
    try:
        config = config.training(**hp)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"hyperparams: {' '.join(str(exc).split())}") from exc
    return config


def _observation_filter(cfg: Mapping[str, Any]) -> dict[str, Any]:
    if not cfg.get("obs_filter"):
        return {}
    from ray.rllib.connectors.env_to_module.mean_std_filter import MeanStdFilter

    def connector(env: Any = None, spaces: Any = None, device: Any = None) -> Any:
        return MeanStdFilter(multi_agent=True, clip_by_value=10.0)

    return {"env_to_module_connector": connector}


@contextlib.contextmanager
def ray_session(num_env_runners: int, verbose: int = 0) -> Iterator[Any]:
    """Ray, connected for the run: an existing ``ray.init`` is reused; with ``RAY_ADDRESS``
    the cluster there; else a local instance with this machine's CPUs (shut down after).

    Raises:
        ImportError: ray is missing (with the install hint).
        ValueError: more env runners than the Ray instance has CPUs.
    """
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        previous = signal.getsignal(signal.SIGTERM)
        address = os.environ.get("RAY_ADDRESS") or None
        quiet = {"log_to_driver": verbose > 0, "logging_level": logging.INFO if verbose else
                 logging.ERROR, "include_dashboard": False}
        if address:
            ray.init(address=address, **quiet)
        else:
            ray.init(address="local", num_cpus=os.cpu_count() or 1, **quiet)
        started = True
        # ray.init makes SIGTERM exit at once; keep the handler that saves a checkpoint
        if threading.current_thread() is threading.main_thread() and callable(previous):
            signal.signal(signal.SIGTERM, previous)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if num_env_runners > cpus:
            address = os.environ.get("RAY_ADDRESS")
            where = (f"the Ray cluster at {address} has {cpus} (add nodes or use fewer runners)"
                     if address else f"this machine's Ray instance has {cpus} (set RAY_ADDRESS "
                     "to use a cluster)")
            raise ValueError(f"num_env_runners: {num_env_runners} env runners need "
                             f"{num_env_runners} CPUs; {where}")
        yield ray
    finally:
        if started:
            ray.shutdown()


# -- checkpoints -------------------------------------------------------------------------------


def list_checkpoints(folder: str) -> list[tuple[int, str]]:
    """``(timesteps, path)`` of the complete Algorithm checkpoints in ``folder``, oldest first."""
    return _list(folder, "", is_algorithm_checkpoint)


def save_checkpoint(algo: Any, folder: str, timesteps: int, keep: int) -> str:
    """``algo.save_to_path`` into ``folder/ckpt_<timesteps>/`` atomically; keep the last ``keep``."""
    path = checkpoint_path(folder, timesteps)
    if not is_algorithm_checkpoint(path):
        with atomic_dir(path) as tmp:
            algo.save_to_path(tmp)
    for _, old in list_checkpoints(folder)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return path


def verify_checkpoint(path: str) -> None:
    """Unpickle every ``.pkl`` file of a checkpoint, so a corrupt one is refused before the
    (slow) algorithm build; ``restore_from_path`` still reports what this misses.

    Raises:
        ValueError: a file that cannot be read or unpickled.
    """
    import pickle

    for root, _, files in os.walk(path):
        for name in sorted(files):
            if name.endswith(".pkl"):
                file = os.path.join(root, name)
                try:
                    with open(file, "rb") as fh:
                        pickle.load(fh)
                except Exception as exc:  # any unpickling error means "unusable file"
                    raise ValueError(f"checkpoint: cannot load {path} ({os.path.relpath(file, path)}"
                                     f": {type(exc).__name__}: {exc})") from exc


def save_model(checkpoint: str, path: str) -> None:
    """Copy the modules of an Algorithm checkpoint into ``path`` (the run's ``model/``),
    atomically, with the observation filter's statistics as an ``.npz`` when the run
    trained behind one (``obs_filter: true``)."""
    modules = os.path.join(checkpoint, ALGORITHM_MODULE_PATH)
    observation_filter = observation_filter_of(modules)
    with atomic_dir(path) as tmp:
        os.rmdir(tmp)
        shutil.copytree(modules, tmp)
        if observation_filter is not None:
            observation_filter.save(os.path.join(tmp, RLLIB_FILTER_FILE))


# -- metrics -----------------------------------------------------------------------------------


def _sum(value: Any) -> float:
    if isinstance(value, Mapping):
        return float(sum(float(v) for v in value.values()))
    return float(value or 0.0)


def iteration_stats(result: Mapping[str, Any], m: int, reward_scale: float) -> dict[str, Any]:
    """What the run logs from one ``algo.train()`` result.

    ``timesteps`` are robot-steps (agent steps summed over robots);
    ``return_per_robot`` is the mean over robots of RLlib's per-agent episode
    return (averaged over its window of recent episodes, see
    ``metrics_num_episodes_for_smoothing``), divided by ``reward_scale``.
    """
    er = result.get("env_runners", {})
    agent_steps = er.get("num_agent_steps_sampled_lifetime")
    env_steps = float(er.get("num_env_steps_sampled_lifetime", 0.0))
    timesteps = round(_sum(agent_steps)) if agent_steps else round(env_steps * m)
    per_agent = er.get("agent_episode_returns_mean")
    ret = None
    if isinstance(per_agent, Mapping) and per_agent:
        ret = float(sum(per_agent.values()) / len(per_agent)) / reward_scale
    sampled = float(er.get("num_env_steps_sampled", 0.0))
    sample_time = float(result.get("timers", {}).get("env_runner_sampling_timer", 0.0))
    learners = {pid: v for pid, v in result.get("learners", {}).items()
                if isinstance(v, Mapping) and not pid.startswith("__")}
    return {
        "iteration": int(result.get("training_iteration", 0)),
        "timesteps": timesteps,
        "env_steps": round(env_steps),
        "episodes": int(er.get("num_episodes_lifetime", 0) or 0),
        "return_per_robot": ret,
        "episode_length": er.get("episode_len_mean"),
        "sample_env_steps_per_s": sampled / sample_time if sample_time > 0 else None,
        "iteration_s": float(result.get("time_this_iter_s", 0.0)),
        "learners": learners,
    }


#: TensorBoard tags of the learner statistics (RLlib name -> SB3-like name).
_LEARNER_TAGS = {"policy_loss": "policy_loss", "vf_loss": "value_loss", "entropy": "entropy",
                 "mean_kl_loss": "approx_kl", "vf_explained_var": "explained_variance",
                 "total_loss": "loss"}


def _scalars(stats: Mapping[str, Any]) -> dict[str, float]:
    out = {"time/iterations": stats["iteration"], "time/env_steps": stats["env_steps"]}
    if stats["return_per_robot"] is not None:
        out["rollout/ep_rew_mean"] = stats["return_per_robot"]
    if stats["episode_length"] is not None:
        out["rollout/ep_len_mean"] = stats["episode_length"]
    if stats["sample_env_steps_per_s"] is not None:
        out["time/sample_env_steps_per_s"] = stats["sample_env_steps_per_s"]
    several = len(stats["learners"]) > 1
    for pid, values in stats["learners"].items():
        for key, tag in _LEARNER_TAGS.items():
            if key in values:
                out[f"train/{pid}/{tag}" if several else f"train/{tag}"] = values[key]
    return {k: float(v) for k, v in out.items() if v is not None and math.isfinite(float(v))}


# -- training ----------------------------------------------------------------------------------


def _start(run: Run, cfg: Mapping[str, Any], num_env_runners: int) -> dict[str, Any]:
    """Create a fresh run directory; returns its ``run.json`` content."""
    import ray

    config = make_config(cfg["scenario"], cfg["env"])
    run.create(dump(cfg))
    return run.start_info(
        cfg, config.name, json_safe(cfg["env"]), framework=FRAMEWORK, policies=cfg["policies"],
        policy_mapping=policy_mapping(cfg, config.m), num_env_runners=num_env_runners,
        num_envs_per_env_runner=cfg["num_envs_per_env_runner"], ray_version=ray.__version__,
        obs_filter=bool(cfg.get("obs_filter")), num_env_steps=0, training_iteration=0,
        model=RLLIB_MODEL_DIR)


def train(
    cfg: Mapping[str, Any],
    run_dir: str,
    resume: bool = False,
    num_env_runners: int | None = None,
    progress: bool = True,
    verbose: int = 0,
    log: Log = print,
    max_seconds: float | None = None,
) -> dict[str, Any]:
    """Train (or resume) an RLlib run; returns its final ``run.json`` content.

    Args:
        cfg: A validated RLlib config (:func:`baselines.training_config.validate`).
        run_dir: The run directory.
        resume: Continue from the latest checkpoint of ``run_dir`` (iterations,
            step counts, optimiser state and the learning curve continue).
        num_env_runners: Env runner processes (``None``: the config's).
        progress: Print one line per training iteration.
        verbose: Ray / RLlib verbosity (0: errors only).
        log: Where progress messages go.
        max_seconds: Stop after the first iteration that ends past this wall
            time (then save and compare as usual; ``--resume`` can continue).

    Raises:
        ImportError: ray is missing (with the install hint).
        ValueError: bad config, runner count or checkpoint.
    """
    import torch

    from .evaluate import compare_with_expert

    runners = cfg["num_env_runners"] if num_env_runners is None else num_env_runners
    integer("num_env_runners", runners, low=0)
    run = Run(run_dir)
    m = make_config(cfg["scenario"], cfg["env"]).m
    ckpt = None
    if resume:
        info = run.info()
        found = list_checkpoints(run.checkpoints)
        if not found:
            raise ValueError(f"run-dir: {run.checkpoints} holds no RLlib checkpoint to resume "
                             "from")
        ckpt = found[-1]
        import_ray()
        verify_checkpoint(ckpt[1])
    torch.set_num_threads(cfg["torch_threads"])
    with ray_session(runners, verbose):
        # new episodes on resume, not a replay of the first ones: seed by the checkpoint's step
        seed = cfg["seed"] + (ckpt[0] if ckpt else 0)
        if not verbose:
            logging.getLogger("ray.rllib").setLevel(logging.ERROR)
        config = ppo_config(cfg, runners, seed, verbose)
        try:
            config.validate()
        except ValueError as exc:  # RLlib's own checks of the settings, e.g. batch sizes
            reason = " ".join(str(exc).split("\nTo suppress")[0].split())
            raise ValueError(f"hyperparams: RLlib refuses the config ({reason})") from exc
        if not resume:
            info = _start(run, cfg, runners)
        algo = config.build_algo()
        try:
            if ckpt is not None:
                try:
                    algo.restore_from_path(ckpt[1])
                except Exception as exc:  # corrupt or foreign files
                    raise ValueError(f"checkpoint: cannot load {ckpt[1]} ({type(exc).__name__}: "
                                     f"{' '.join(str(exc).split())[:300]})") from exc
                truncate_curve(run.file(CURVE_FILE), ckpt[0])
                log(f"resuming {run.path} from {ckpt[0]} timesteps "
                    f"(iteration {algo.training_iteration})")
            info.update(timesteps=int(cfg["timesteps"]), status="running",
                        num_env_runners=runners)
            run.write_info(info)
            info = _train_loop(algo, run, cfg, info, m, progress, log, max_seconds)
        finally:
            algo.stop()
    log(f"saved {run.file(RLLIB_MODEL_DIR)} after {info['num_timesteps']} timesteps "
        f"({info['wall_time_s']:.1f} s)")
    if compare_with_expert(run, cfg, log) is not None:
        info["comparison"] = "comparison.json"
        run.write_info(info)
        log(f"wrote {run.file('comparison.md')}")
    return info


def _train_loop(algo: Any, run: Any, cfg: Mapping[str, Any], info: dict[str, Any], m: int,
                progress: bool, log: Log, max_seconds: float | None) -> dict[str, Any]:
    """Iterate ``algo.train()`` until the timestep target or the time limit; checkpoint,
    log and save the model. Returns the updated run info."""
    from torch.utils.tensorboard import SummaryWriter

    target, ck = int(cfg["timesteps"]), cfg["checkpoint"]
    wall_before = float(info.get("wall_time_s", 0.0))
    timesteps = int(info.get("num_timesteps", 0))
    curve = LearningCurve(run.file(CURVE_FILE), cfg["log"]["every"], timesteps, wall_before)
    next_ckpt = next_due(timesteps, ck["every"])
    writer = SummaryWriter(run.file(TB_DIR, f"RLLIB_{cfg['algo'].upper()}_1"))
    started = time.time()
    stats: dict[str, Any] = {}

    def record(status: str) -> str:
        path = save_checkpoint(algo, run.checkpoints, timesteps, ck["keep"])
        info.update(status=status, num_timesteps=timesteps,
                    num_env_steps=int(stats.get("env_steps", info.get("num_env_steps", 0))),
                    training_iteration=int(algo.training_iteration),
                    wall_time_s=round(wall_before + time.time() - started, 3))
        run.write_info(info)
        return path

    try:
        while timesteps < target:
            if max_seconds is not None and time.time() - started >= max_seconds:
                break
            stats = iteration_stats(algo.train(), m, cfg["reward_scale"])
            timesteps = stats["timesteps"]
            for tag, value in _scalars(stats).items():
                writer.add_scalar(tag, value, timesteps)
            if curve.due(timesteps) and stats["return_per_robot"] is not None:
                # RLlib's windowed per-robot return; it reports no spread
                curve.add(timesteps, stats["episodes"], stats["return_per_robot"], math.nan,
                          stats["episode_length"], time.time() - started)
            if timesteps >= next_ckpt:
                record("running")
                next_ckpt = next_due(timesteps, ck["every"])
            if progress:
                ret = stats["return_per_robot"]
                rate = stats["sample_env_steps_per_s"]
                log(f"iteration {stats['iteration']}: {timesteps}/{target} robot-steps, "
                    f"return/robot {'n/a' if ret is None else f'{ret:.4g}'}, "
                    f"sampling {'n/a' if rate is None else f'{rate:.0f}'} env-steps/s, "
                    f"{time.time() - started:.0f} s")
    except KeyboardInterrupt:
        record("interrupted")
        log(f"interrupted at {timesteps} timesteps; checkpoint saved, continue with "
            f"--run-dir {run.path} --resume")
        raise
    finally:
        writer.close()
    status = "time_limit" if timesteps < target else "finished"
    path = record(status)
    save_model(path, run.file(RLLIB_MODEL_DIR))
    return info
