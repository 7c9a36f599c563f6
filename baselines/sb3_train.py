"""SB3 training on the run layer: one policy shared by all robots on the native batched
VecEnv, atomic checkpoints, the learning curve, resume, and the final comparison with the
expert. ``python -m baselines.train`` (:mod:`baselines.train`) calls :func:`train`.

The training env is ``FormationSB3VecEnv`` -> ``VecMonitor`` -> ``VecNormalize``; SB3
counts timesteps as robot-steps (one env step of ``n_envs`` copies of an m-robot scenario
is ``n_envs * m`` timesteps). Besides the run layer's files (:mod:`baselines.runs`) a run
holds::

    model.zip, vecnormalize.npz       the final model and its VecNormalize statistics
    checkpoints/ckpt_<t>.zip          the last K checkpoints, each with
    checkpoints/ckpt_<t>_vecnormalize.npz   its statistics (:mod:`baselines.vecnormalize`)
    checkpoints/replay_buffer.pkl     an off-policy model's replay buffer (checkpoint.replay_buffer)
    bc_history.csv                    behaviour-cloning losses per epoch (bc, --init-from-expert)

Each checkpoint file is written to a temporary name in the same folder and renamed into
place, the statistics before the model, so a checkpoint whose ``.zip`` exists is
complete; an interrupted write leaves only a (dot-named) temporary file, which is
removed, never a truncated checkpoint. ``model.zip`` and ``replay_buffer.pkl`` are SB3's
own formats, which unpickle when loaded: load only run directories you trust.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from formation_envs.atomic import atomic_path

from .algos import BC_MODEL_ALGO, algo_class, sb3_kwargs
from .overrides import json_safe, make_config, merge_overrides
from .runs import (
    BC_HISTORY_FILE,
    CURVE_FILE,
    MODEL_FILE,
    TB_DIR,
    VECNORMALIZE_FILE,
    LearningCurve,
    Run,
    checkpoint_path,
    next_due,
    truncate_curve,
    write_csv_atomic,
)
from .runs import list_checkpoints as _list
from .training_config import dump, team_configs
from .vecnormalize import find_statistics, load_vecnormalize, save_vecnormalize, statistics_path

#: The replay buffer of an off-policy model (one file, overwritten at each checkpoint).
REPLAY_BUFFER_FILE = "replay_buffer.pkl"

Log = Callable[[str], None]


# -- checkpoints -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint on disk.

    Attributes:
        timesteps: The model's ``num_timesteps`` when it was saved.
        model: Path of the model ``.zip``.
        vecnormalize: Path of its VecNormalize statistics (``None`` if it had none).
    """

    timesteps: int
    model: str
    vecnormalize: str | None


def save_model(model: Any, path: str) -> None:
    """``model.save`` into a temporary file, then rename onto ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        model.save(fh)


def list_checkpoints(folder: str) -> list[Checkpoint]:
    """The complete checkpoints in ``folder``, oldest first (temporary files ignored)."""
    out = []
    for timesteps, path in _list(folder, ".zip", os.path.isfile):
        vn = statistics_path(path)
        out.append(Checkpoint(timesteps, path, vn if os.path.isfile(vn) else None))
    return out


def latest_checkpoint(folder: str) -> Checkpoint | None:
    """The newest complete checkpoint, or ``None``."""
    found = list_checkpoints(folder)
    return found[-1] if found else None


def save_checkpoint(model: Any, vecnormalize: Any, folder: str, keep: int,
                    replay_buffer: bool = False) -> Checkpoint:
    """Save a checkpoint at the model's current timestep and drop all but the last ``keep``.

    Args:
        model: The SB3 model.
        vecnormalize: Its ``VecNormalize`` wrapper, or ``None``.
        folder: The checkpoint folder.
        keep: Number of checkpoints to keep.
        replay_buffer: Also save the replay buffer of an off-policy model (one
            file, overwritten).
    """
    os.makedirs(folder, exist_ok=True)
    path = checkpoint_path(folder, model.num_timesteps, ".zip")
    vn_path = None
    if vecnormalize is not None:
        vn_path = statistics_path(path)
        save_vecnormalize(vecnormalize, vn_path)
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        with atomic_path(os.path.join(folder, REPLAY_BUFFER_FILE)) as tmp:
            model.save_replay_buffer(tmp)
    save_model(model, path)
    for old in list_checkpoints(folder)[:-keep]:
        for p in (old.model, old.vecnormalize):
            if p is not None and os.path.exists(p):
                os.unlink(p)
    return Checkpoint(int(model.num_timesteps), path, vn_path)


# -- callbacks -------------------------------------------------------------------------------


class AtomicCheckpointCallback(BaseCallback):
    """Save an atomic checkpoint every ``every`` timesteps (:func:`save_checkpoint`).

    Named apart from SB3's ``CheckpointCallback``: this one writes the atomic checkpoints
    (model, ``VecNormalize`` statistics, optionally the replay buffer) that ``train
    --resume`` reads, and keeps the last ``keep``.

    Args:
        folder: Checkpoint folder.
        every: Interval [timesteps].
        keep: Checkpoints kept.
        vecnormalize: The training env's ``VecNormalize`` (or ``None``).
        replay_buffer: Also save an off-policy model's replay buffer.
    """

    def __init__(self, folder: str, every: int, keep: int, vecnormalize: Any = None,
                 replay_buffer: bool = False) -> None:
        super().__init__()
        self.folder, self.every, self.keep = folder, every, keep
        self.vecnormalize = vecnormalize
        self.replay_buffer = replay_buffer
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = next_due(self.model.num_timesteps, self.every)

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self._next:
            self.save()
            self._next = next_due(self.model.num_timesteps, self.every)
        return True

    def save(self) -> None:
        """Save a checkpoint now."""
        save_checkpoint(self.model, self.vecnormalize, self.folder, self.keep, self.replay_buffer)


class TimeLimitCallback(BaseCallback):
    """Stop training once ``seconds`` of wall time have passed since ``learn`` started.

    SB3 ends ``learn`` cleanly when a callback returns ``False``; the run is then
    saved and compared as if its timestep budget were spent.
    """

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = float(seconds)
        self.reached = False
        self._t0 = 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.time()

    def _on_step(self) -> bool:
        self.reached = time.time() - self._t0 >= self.seconds
        return not self.reached


class LearningCurveCallback(BaseCallback):
    """Rows of ``learning_curve.csv`` (:class:`baselines.runs.LearningCurve`) every
    ``every`` timesteps.

    Each row has the mean and std of the returns of the robot-episodes that ended since
    the previous row (VecMonitor's per-row episode returns, i.e. each robot's own reward
    summed; their mean over robots equals the Gymnasium view's return), the number of
    episodes so far and the wall time.

    Args:
        path: The CSV file.
        every: Interval [timesteps].
        wall_offset: Wall time of the run before this session [s].
    """

    def __init__(self, path: str, every: int, wall_offset: float = 0.0) -> None:
        super().__init__()
        self.path, self.every, self.wall_offset = path, every, wall_offset
        self.curve: LearningCurve | None = None
        self._returns: list[float] = []
        self._lengths: list[float] = []
        self._t0 = 0.0

    def _on_training_start(self) -> None:
        self.curve = LearningCurve(self.path, self.every, self.model.num_timesteps,
                                   self.wall_offset)
        self._t0 = time.time()

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            ep = info.get("episode")
            if ep is not None:
                self._returns.append(float(ep["r"]))
                self._lengths.append(float(ep["l"]))
        if self.curve is not None and self.curve.due(self.model.num_timesteps):
            self.flush()
        return True

    def flush(self) -> None:
        """Write a row if episodes ended since the last one."""
        if not self._returns or self.curve is None:
            return
        self.curve.add(self.model.num_timesteps, self.curve.episodes + len(self._returns),
                       float(np.mean(self._returns)), float(np.std(self._returns)),
                       float(np.mean(self._lengths)), time.time() - self._t0)
        self._returns.clear()
        self._lengths.clear()

    def _on_training_end(self) -> None:
        self.flush()


# -- training --------------------------------------------------------------------------------


def make_envs(cfg: Mapping[str, Any], seed: int, vecnormalize_path: str | None = None):
    """The training VecEnv: ``FormationSB3VecEnv`` -> ``VecMonitor`` -> ``VecNormalize``
    (with ``team_sizes`` or ``env_variants``, one ``FormationSB3VecEnv`` per size or
    variant in a :class:`~baselines.team_mix.TeamMixVecEnv`).

    Args:
        cfg: The run's config.
        seed: Seed of the envs.
        vecnormalize_path: Statistics to continue from (resume), else fresh ones.

    Returns:
        ``(env, vecnormalize)``: the outermost env and the ``VecNormalize`` (or
        ``None`` when neither observations nor rewards are normalised).
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    from .team_mix import TeamMixVecEnv

    configs = team_configs(cfg)
    if len(configs) == 1:
        rows = FormationSB3VecEnv(configs[0], num_envs=cfg["n_envs"], seed=seed)
    else:  # one VecEnv per team size or variant, their rows end to end (row r: seed + r)
        label = "env_variants" if cfg.get("env_variants") else "team_sizes"
        rows = TeamMixVecEnv([FormationSB3VecEnv(c, num_envs=cfg["n_envs"]) for c in configs],
                             label=label)
        rows.seed(seed)
    venv = VecMonitor(rows)
    if vecnormalize_path is not None:
        vn = load_vecnormalize(vecnormalize_path, venv, training=True)
        return vn, vn
    vcfg = cfg["vecnormalize"]
    if not (vcfg.get("norm_obs") or vcfg.get("norm_reward")):
        return venv, None
    gamma = float(cfg["hyperparams"].get("gamma", 0.99))
    vn = VecNormalize(venv, gamma=gamma, **vcfg)
    return vn, vn


def model_kwargs(cfg: Mapping[str, Any], n_rows: int) -> dict[str, Any]:
    """The SB3 constructor arguments of the run's algorithm (``bc``: PPO's).

    Raises:
        ValueError: a hyperparameter the algorithm does not take, or a bad value.
    """
    algo = cfg["algo"]
    return sb3_kwargs(BC_MODEL_ALGO if algo == "bc" else algo, cfg["hyperparams"], n_rows)


def _resume(run: Run, cfg: Mapping[str, Any], verbose: int, log: Log):
    """``(model, env, vecnormalize, info)`` from the run's latest checkpoint."""
    info = run.info()
    ckpt = latest_checkpoint(run.checkpoints)
    if ckpt is None:
        raise ValueError(f"run-dir: {run.checkpoints} holds no checkpoint to resume from")
    stats = find_statistics(ckpt.model)  # refuses the pickle of an earlier version
    # new episodes, not a replay of the first ones: seed by the checkpoint's timestep
    env, vn = make_envs(cfg, cfg["seed"] + ckpt.timesteps, stats)
    try:
        model = algo_class(cfg["algo"]).load(ckpt.model, env=env, device="cpu",
                                             verbose=verbose, tensorboard_log=run.file(TB_DIR))
    except Exception as exc:  # corrupt or foreign file
        raise ValueError(f"checkpoint: cannot load {ckpt.model} ({exc})") from exc
    replay = os.path.join(run.checkpoints, REPLAY_BUFFER_FILE)
    if hasattr(model, "load_replay_buffer") and os.path.isfile(replay):
        model.load_replay_buffer(replay)
    truncate_curve(run.file(CURVE_FILE), ckpt.timesteps)
    info.update(timesteps=int(cfg["timesteps"]), status="running")
    run.write_info(info)
    log(f"resuming {run.path} from {ckpt.timesteps} timesteps")
    return model, env, vn, info


def _create(run: Run, cfg: Mapping[str, Any], init_from_expert: bool, verbose: int, log: Log):
    """``(model, env, vecnormalize, info)`` of a fresh run (behaviour-cloned if asked)."""
    from .bc import clone_expert

    algo = cfg["algo"]
    config = make_config(cfg["scenario"], cfg["env"])
    env, vn = make_envs(cfg, cfg["seed"])
    n_rows = env.num_envs  # robot rows: n_envs copies of every team size
    run.create(dump(cfg))
    info = run.start_info(cfg, config.name, json_safe(cfg["env"]),
                          model_algo=BC_MODEL_ALGO if algo == "bc" else algo,
                          n_envs=cfg["n_envs"], rows=n_rows,
                          init_from_expert=bool(init_from_expert or algo == "bc"))
    model = algo_class(algo)("MlpPolicy", env, seed=cfg["seed"], device="cpu", verbose=verbose,
                             tensorboard_log=run.file(TB_DIR), **model_kwargs(cfg, n_rows))
    if info["init_from_expert"]:
        section = cfg["bc"]
        if "gamma" in cfg["hyperparams"]:  # value targets in the critic's discount
            section = merge_overrides(section,
                                      {"training": {"gamma": cfg["hyperparams"]["gamma"]}})
        bc = clone_expert(model, vn, config, section, cfg["seed"], log, finetune=algo != "bc")
        write_csv_atomic(run.file(BC_HISTORY_FILE), bc["history"])
        final = {k: v for k, v in bc["history"][-1].items() if k != "epoch"}
        info["bc"] = {"dataset_rows": bc["dataset_rows"], "epochs": len(bc["history"]),
                      "dagger_rounds": len(bc["dagger"]), **final}
    run.write_info(info)
    return model, env, vn, info


def train(
    cfg: Mapping[str, Any],
    run_dir: str,
    resume: bool = False,
    init_from_expert: bool = False,
    progress: bool = True,
    verbose: int = 0,
    log: Log = print,
    max_seconds: float | None = None,
) -> dict[str, Any]:
    """Train (or resume) an SB3 run; returns its final ``run.json`` content.

    Args:
        cfg: A validated SB3 config (:func:`baselines.training_config.validate`).
        run_dir: The run directory.
        resume: Continue from the latest checkpoint of ``run_dir``.
        init_from_expert: Behaviour-clone the expert before RL (on-policy and
            off-policy actors; see :mod:`baselines.bc`).
        progress: Show SB3's progress bar.
        verbose: SB3 verbosity.
        log: Where progress messages go.
        max_seconds: Stop training after this much wall time (then save and
            compare as usual; ``--resume`` can continue).
    """
    import torch

    from .evaluate import compare_with_expert

    torch.set_num_threads(cfg["torch_threads"])
    run = Run(run_dir)
    started = time.time()
    if resume:
        model, env, vn, info = _resume(run, cfg, verbose, log)
    else:
        model, env, vn, info = _create(run, cfg, init_from_expert, verbose, log)
    wall_before = float(info.get("wall_time_s", 0.0))
    ck = cfg["checkpoint"]
    if cfg["algo"] != "bc" and model.num_timesteps < cfg["timesteps"]:
        checkpoints = AtomicCheckpointCallback(run.checkpoints, ck["every"], ck["keep"], vn,
                                               ck["replay_buffer"])
        curve = LearningCurveCallback(run.file(CURVE_FILE), cfg["log"]["every"], wall_before)
        callbacks: list[Any] = [checkpoints, curve]
        if max_seconds is not None:
            callbacks.append(TimeLimitCallback(max_seconds))
        try:
            model.learn(total_timesteps=cfg["timesteps"] - model.num_timesteps,
                        callback=callbacks, progress_bar=progress,
                        reset_num_timesteps=not resume, tb_log_name=cfg["algo"].upper())
        except KeyboardInterrupt:
            checkpoints.save()
            info.update(status="interrupted", num_timesteps=int(model.num_timesteps),
                        wall_time_s=round(wall_before + time.time() - started, 3))
            run.write_info(info)
            log(f"interrupted at {model.num_timesteps} timesteps; checkpoint saved, "
                f"continue with --run-dir {run.path} --resume")
            raise
    save_checkpoint(model, vn, run.checkpoints, ck["keep"], ck["replay_buffer"])
    if vn is not None:
        save_vecnormalize(vn, run.file(VECNORMALIZE_FILE))
    save_model(model, run.file(MODEL_FILE))
    info.update(status="finished", num_timesteps=int(model.num_timesteps),
                wall_time_s=round(wall_before + time.time() - started, 3))
    if max_seconds is not None and model.num_timesteps < cfg["timesteps"]:
        info["status"] = "time_limit"  # stopped by --max-minutes; --resume continues
    run.write_info(info)
    log(f"saved {run.file(MODEL_FILE)} after {model.num_timesteps} timesteps "
        f"({info['wall_time_s']:.1f} s)")
    env.close()
    if compare_with_expert(run, cfg, log) is not None:
        info["comparison"] = "comparison.json"
        run.write_info(info)
        log(f"wrote {run.file('comparison.md')}")
    return info
