"""``python -m baselines.train``: train an SB3 agent (one policy shared by all robots) on the
native batched VecEnv, checkpoint it, and compare it with the expert on the same seeds.

Examples::

    python -m baselines.train --algo ppo --scenario triangle --timesteps 2000000
    python -m baselines.train --algo ppo --init-from-expert --run-dir runs/ppo_bc_triangle
    python -m baselines.train --algo bc --scenario triangle_obstacle
    python -m baselines.train --run-dir runs/ppo_triangle --resume --timesteps 4000000
    python -m baselines.train --algo sac --hp learning_rate=1e-3 --set max_cycles=400
    python -m baselines.train --framework rllib --algo ppo --num-env-runners 2 --max-minutes 30

``--framework rllib`` trains multi-agent PPO with RLlib instead (one shared policy,
or one per robot; a Ray cluster through ``RAY_ADDRESS``): see :mod:`baselines.rllib_train`.

Hyperparameters live in ``baselines/configs/<algo>.yaml`` (or ``--config FILE``);
``--hp KEY=VALUE`` and ``-o SECTION.KEY=VALUE`` override single entries. Run
directory layout (``--run-dir``, default ``runs/<algo>_<scenario>_s<seed>``)::

    config.yaml                  the resolved config the run uses
    run.json                     algo, scenario, seed, timesteps, status (read by evaluate)
    model.zip, vecnormalize.pkl  the final model and its observation/reward statistics
    checkpoints/ckpt_<t>.zip     the last K checkpoints (+ ckpt_<t>_vecnormalize.pkl)
    learning_curve.csv           episode returns over timesteps
    bc_history.csv               behaviour-cloning losses per epoch (bc / --init-from-expert)
    tb/                          TensorBoard logs
    evaluation/{model,expert}.json, evaluation/{model,expert}_test.json (test split),
                                 comparison.json, comparison.md

``--max-minutes 30`` bounds a run by wall time (then it is saved and compared as
usual); without ``--timesteps`` the wall time alone decides (the config's default
``timesteps`` does not cap it); SIGTERM (e.g. from ``timeout``) and Ctrl-C save a checkpoint first, so
``--resume`` continues either.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import io
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from formation_envs.atomic import write_json_atomic, write_text_atomic
from formation_envs.config import SPLITS

from .algos import BC_MODEL_ALGO, ON_POLICY, algo_class, algo_names, sb3_kwargs
from .cli import ArgumentParser, nonnegative_int, positive_float, positive_int, run
from .hyperparams import apply_arguments, config_path, dump, load_config, read_yaml, validate
from .models import MODEL_FILE, RUN_FILE, VECNORMALIZE_FILE, read_run_file
from .overrides import json_safe, make_config, merge_overrides, resolve_scenario

#: Training frameworks: stable-baselines3 (default) and RLlib (:mod:`baselines.rllib_train`).
FRAMEWORKS = ("sb3", "rllib")

RUN_SCHEMA_VERSION = 1
CONFIG_COPY = "config.yaml"
CURVE_FILE = "learning_curve.csv"
BC_HISTORY_FILE = "bc_history.csv"
EVAL_DIR = "evaluation"

Log = Callable[[str], None]


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def default_run_dir(cfg: Mapping[str, Any], init_from_expert: bool) -> str:
    """``runs/<algo>[_bc]_<scenario>_s<seed>``."""
    tag = cfg["algo"] + ("_bc" if init_from_expert else "")
    return os.path.join("runs", f"{tag}_{resolve_scenario(cfg['scenario'])}_s{cfg['seed']}")


def make_envs(cfg: Mapping[str, Any], seed: int, vecnormalize_path: str | None = None):
    """The training VecEnv: ``FormationSB3VecEnv`` -> ``VecMonitor`` -> ``VecNormalize``.

    Returns:
        ``(env, vecnormalize)``: the outermost env and the ``VecNormalize`` (or
        ``None`` when neither observations nor rewards are normalised).
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    config = make_config(cfg["scenario"], cfg["env"])
    venv = VecMonitor(FormationSB3VecEnv(config, num_envs=cfg["n_envs"], seed=seed))
    if vecnormalize_path is not None:
        vn = VecNormalize.load(vecnormalize_path, venv)
        vn.training = True
        return vn, vn
    vcfg = cfg["vecnormalize"]
    if not (vcfg.get("norm_obs") or vcfg.get("norm_reward")):
        return venv, None
    gamma = float(cfg["hyperparams"].get("gamma", 0.99))
    vn = VecNormalize(venv, gamma=gamma, **vcfg)
    return vn, vn


def _model_kwargs(cfg: Mapping[str, Any], algo: str, n_rows: int) -> dict[str, Any]:
    return sb3_kwargs(BC_MODEL_ALGO if algo == "bc" else algo, cfg["hyperparams"], n_rows)


def _write_csv(path: str, rows: Sequence[Mapping[str, Any]]) -> None:
    if not rows:
        return
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, buf.getvalue())


class Run:
    """A training run directory (see the module docstring for its layout)."""

    def __init__(self, path: str) -> None:
        self.path = os.path.abspath(path)

    def file(self, *parts: str) -> str:
        return os.path.join(self.path, *parts)

    @property
    def checkpoints(self) -> str:
        return self.file("checkpoints")

    def info(self) -> dict[str, Any]:
        data = read_run_file(self.path)
        if data is None:
            raise ValueError(f"run-dir: {self.path} has no {RUN_FILE} (nothing to resume)")
        return data

    def write_info(self, info: Mapping[str, Any]) -> None:
        write_json_atomic(self.file(RUN_FILE), {**info, "updated": _now()})


def compare_with_expert(run: Run, cfg: Mapping[str, Any], log: Log) -> dict[str, Any] | None:
    """Evaluate the saved model and the expert on the same seeds; write the comparison.

    Loads the model from the run directory exactly as ``evaluate`` does.
    Writes ``evaluation/model.json``, ``evaluation/expert.json`` (the training split),
    ``evaluation/model_test.json``, ``evaluation/expert_test.json`` (the held-out test
    split, same seeds),
    ``comparison.json`` and ``comparison.md``; returns the comparison document
    (``None`` when ``eval.episodes`` is 0).
    """
    from .evaluate import evaluate, format_table
    from .results import write_result
    from .stats import INTERVAL_METHOD
    from .tables import comparison_document, markdown_table

    episodes, seed = cfg["eval"]["episodes"], cfg["eval"]["seed"]
    if episodes == 0:
        return None
    results, files = [], []
    for split in SPLITS:  # the table compares on the training split
        for spec, name in (("expert", "expert"), (run.path, "model")):
            _, result, info = evaluate(cfg["scenario"], spec, episodes=episodes, seed=seed,
                                       overrides=cfg["env"], split=split)
            path = run.file(EVAL_DIR, f"{name}.json" if split == "train" else
                            f"{name}_{split}.json")
            write_result(path, result)
            log(f"{info.label} on {episodes} episodes (seeds {seed}..{seed + episodes - 1}, "
                f"{split} split):")
            log(format_table(result))
            if split == "train":
                results.append(result)
                files.append(os.path.relpath(path, run.path))
    labels = ["expert", results[1]["policy"]["label"]]
    doc = comparison_document(results, labels, files)
    write_json_atomic(run.file("comparison.json"), doc)
    title = (f"# {labels[1]} vs expert on {results[0]['scenario']}\n\n"
             f"{episodes} episodes, seeds {seed}..{seed + episodes - 1}, train split; "
             f"{INTERVAL_METHOD}.\n\n")
    write_text_atomic(run.file("comparison.md"), title + markdown_table(results, labels))
    return doc


def _resume(run: Run, cfg: Mapping[str, Any], verbose: int, log: Log):
    """``(model, env, vecnormalize, info)`` from the run's latest checkpoint."""
    from .callbacks import truncate_curve
    from .checkpoints import REPLAY_BUFFER_FILE, latest_checkpoint

    info = run.info()
    ckpt = latest_checkpoint(run.checkpoints)
    if ckpt is None:
        raise ValueError(f"run-dir: {run.checkpoints} holds no checkpoint to resume from")
    # new episodes, not a replay of the first ones: seed by the checkpoint's timestep
    env, vn = make_envs(cfg, cfg["seed"] + ckpt.timesteps, ckpt.vecnormalize)
    try:
        model = algo_class(cfg["algo"]).load(ckpt.model, env=env, device="cpu",
                                             verbose=verbose, tensorboard_log=run.file("tb"))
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

    if os.path.isfile(run.file(RUN_FILE)):
        raise ValueError(f"run-dir: {run.path} already holds a run; pass --resume to "
                         "continue it or choose another --run-dir")
    algo = cfg["algo"]
    config = make_config(cfg["scenario"], cfg["env"])
    n_rows = cfg["n_envs"] * config.m
    os.makedirs(run.path, exist_ok=True)
    write_text_atomic(run.file(CONFIG_COPY), dump(cfg))
    info: dict[str, Any] = {
        "schema_version": RUN_SCHEMA_VERSION, "algo": algo,
        "model_algo": BC_MODEL_ALGO if algo == "bc" else algo,
        "scenario": config.name, "overrides": json_safe(cfg["env"]), "seed": cfg["seed"],
        "n_envs": cfg["n_envs"], "rows": n_rows, "timesteps": cfg["timesteps"],
        "num_timesteps": 0, "init_from_expert": bool(init_from_expert or algo == "bc"),
        "config": CONFIG_COPY, "status": "running", "created": _now(), "wall_time_s": 0.0,
    }
    env, vn = make_envs(cfg, cfg["seed"])
    model = algo_class(algo)("MlpPolicy", env, seed=cfg["seed"], device="cpu", verbose=verbose,
                             tensorboard_log=run.file("tb"), **_model_kwargs(cfg, algo, n_rows))
    if info["init_from_expert"]:
        section = cfg["bc"]
        if "gamma" in cfg["hyperparams"]:  # value targets in the critic's discount
            section = merge_overrides(section,
                                      {"training": {"gamma": cfg["hyperparams"]["gamma"]}})
        bc = clone_expert(model, vn, config, section, cfg["seed"], log, finetune=algo != "bc")
        _write_csv(run.file(BC_HISTORY_FILE), bc["history"])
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
    """Train (or resume) a run; returns its final ``run.json`` content.

    Args:
        cfg: A validated config (:func:`baselines.hyperparams.validate`).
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

    from .callbacks import AtomicCheckpointCallback, LearningCurveCallback, TimeLimitCallback
    from .checkpoints import save_checkpoint, save_model, save_vecnormalize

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
        curve = LearningCurveCallback(run.file(CURVE_FILE), cfg["log"]["every"])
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


def _sigterm_as_interrupt() -> None:
    """Make SIGTERM (``timeout``, batch schedulers) stop training like Ctrl-C: the
    checkpoint is saved and ``--resume`` continues."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m baselines.train",
        description="Train an SB3 agent on a formation scenario and compare it with the expert.",
    )
    parser.add_argument("--algo", help=f"one of {', '.join(algo_names())} (its config is "
                        "baselines/configs/<algo>.yaml)")
    parser.add_argument("--config", help="a config file instead of the algorithm's shipped one")
    parser.add_argument("--scenario", help="scenario name or Gymnasium ID (overrides the config)")
    parser.add_argument("--set", dest="env", action="append", default=[], metavar="KEY=VALUE",
                        help="scenario config override, e.g. max_cycles=400 (repeatable)")
    parser.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE",
                        help="hyperparameter override, e.g. learning_rate=1e-4 (repeatable)")
    parser.add_argument("-o", "--override", action="append", default=[], metavar="KEY=VALUE",
                        help="any config entry, e.g. eval.episodes=5, bc.dataset.episodes=16")
    parser.add_argument("--timesteps", type=nonnegative_int,
                        help="total timesteps (robot-steps)")
    parser.add_argument("--seed", type=nonnegative_int,
                        help="seed of the run (model, envs, evaluation; default: the config's)")
    parser.add_argument("--n-envs", type=positive_int, help="scenario copies (VecEnv rows / m)")
    parser.add_argument("--eval-episodes", type=nonnegative_int,
                        help="episodes of the final comparison with the expert (0: none)")
    parser.add_argument("--run-dir", help="run directory (default runs/<algo>_<scenario>_s<seed>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --run-dir from its latest checkpoint")
    parser.add_argument("--init-from-expert", action="store_true",
                        help="behaviour-clone the expert first (config: bc.yaml's bc section)")
    parser.add_argument("--dagger", type=nonnegative_int, metavar="ROUNDS",
                        help="DAgger rounds after behaviour cloning")
    parser.add_argument("--max-minutes", type=positive_float, metavar="MIN",
                        help="stop training after this wall time, then save and compare; "
                             "without --timesteps the wall time alone bounds the run")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    parser.add_argument("--framework", choices=FRAMEWORKS,
                        help="sb3 (default) or rllib: multi-agent PPO on Ray "
                             "(pip install 'formation-envs[rllib]'; see baselines.rllib_train)")
    parser.add_argument("--num-env-runners", type=nonnegative_int, metavar="N",
                        help="rllib: sampling processes (0: in the learner's process)")
    return parser


def resolve_config(args: argparse.Namespace) -> dict[str, Any]:
    """The validated config of a fresh run from the command line."""
    if args.config:
        raw = read_yaml(args.config)
        source = args.config
        if args.algo:
            raw["algo"] = args.algo
    elif args.algo:
        source = config_path(args.algo)
        raw = read_yaml(source)
    else:
        raise ValueError("algo: pass --algo (or --config, or --run-dir with --resume)")
    raw = dict(raw)
    if args.init_from_expert and not raw.get("bc"):
        raw["bc"] = read_yaml(config_path("bc")).get("bc", {})
    apply_arguments(raw, args, {"n_envs": args.n_envs})
    if args.dagger is not None:
        raw.setdefault("bc", {}).setdefault("dagger", {})["rounds"] = args.dagger
    cfg = validate(raw, source)
    cfg["scenario"] = resolve_scenario(cfg["scenario"])
    if args.init_from_expert and cfg["algo"] == "bc":
        raise ValueError("--init-from-expert: bc already is behaviour cloning")
    make_config(cfg["scenario"], cfg["env"])  # fail early on bad overrides
    _model_kwargs(cfg, cfg["algo"], 1)  # and on bad hyperparameters
    return cfg


#: Options that change what a run is; refused with --resume.
_FRESH_ONLY = ("algo", "config", "scenario", "env", "hp", "override", "seed", "n_envs",
               "init_from_expert", "dagger")


def framework_of(args: argparse.Namespace) -> str:
    """``sb3`` or ``rllib``: ``--framework``, else the resumed run's ``run.json``, else a
    ``--config`` file's ``framework`` key, else ``sb3``.

    Raises:
        ValueError: ``--framework`` contradicts the run being resumed.
    """
    framework = args.framework
    if args.resume and args.run_dir:
        info = read_run_file(args.run_dir) or {}
        trained = info.get("framework", "sb3")
        if framework is not None and framework != trained:
            raise ValueError(f"--framework: the run in {args.run_dir} was trained with "
                             f"{trained!r}, not {framework!r}")
        framework = trained
    elif framework is None and args.config:
        from .rllib_train import is_rllib_config

        framework = "rllib" if is_rllib_config(args.config) else None
    return framework or "sb3"


def _main(args: argparse.Namespace) -> int:
    if framework_of(args) == "rllib":
        from .rllib_train import main as rllib_main

        return rllib_main(args)
    if args.num_env_runners is not None:
        raise ValueError("--num-env-runners: only with --framework rllib")
    if args.resume:
        if not args.run_dir:
            raise ValueError("--resume: pass the --run-dir to continue")
        given = [k for k in _FRESH_ONLY if getattr(args, k) not in (None, False, [])]
        if given:
            raise ValueError(f"--resume: --{given[0].replace('_', '-')} cannot be changed when "
                             "resuming (the run's config.yaml is used)")
        cfg = load_config(os.path.join(args.run_dir, CONFIG_COPY))
        info = Run(args.run_dir).info()
        cfg["timesteps"] = int(info.get("timesteps", cfg["timesteps"]))  # the last target
        if args.timesteps is not None:
            cfg["timesteps"] = args.timesteps
        if args.eval_episodes is not None:
            cfg["eval"]["episodes"] = args.eval_episodes
        init = bool(info.get("init_from_expert"))
    else:
        cfg = resolve_config(args)
        init = args.init_from_expert
    if cfg["algo"] not in ON_POLICY and cfg["algo"] != "bc" and init and not args.resume:
        print(f"note: --init-from-expert with {cfg['algo']} clones only the actor; its critic "
              "starts untrained", file=sys.stderr)
    run_dir = args.run_dir or default_run_dir(cfg, init)
    max_seconds = None if args.max_minutes is None else 60.0 * args.max_minutes
    train(cfg, run_dir, resume=args.resume, init_from_expert=init and not args.resume,
          progress=not args.no_progress, verbose=args.verbose, max_seconds=max_seconds)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (2 with a one-line ``error:`` for bad input)."""
    return run(_main, build_parser(), argv)


if __name__ == "__main__":
    _sigterm_as_interrupt()
    sys.exit(main())
