"""``python -m baselines.train``: train an agent on a formation scenario, checkpoint it, and
compare it with the expert on the same seeds; SB3 (default, :mod:`baselines.sb3_train`) or
RLlib (``--framework rllib``, :mod:`baselines.rllib_train`).

Examples::

    python -m baselines.train --algo ppo --scenario triangle --timesteps 2000000
    python -m baselines.train --algo ppo --init-from-expert --run-dir runs/ppo_bc_triangle
    python -m baselines.train --algo bc --scenario triangle_obstacle
    python -m baselines.train --run-dir runs/ppo_triangle --resume --timesteps 4000000
    python -m baselines.train --algo sac --hp learning_rate=1e-3 --set max_cycles=400
    python -m baselines.train --framework rllib --algo ppo --num-env-runners 2 --max-minutes 30

This module is the command line only: the config (``baselines/configs/<algo>.yaml``,
``configs/rllib/<algo>.yaml`` or ``--config FILE``, with ``--hp KEY=VALUE`` and
``-o SECTION.KEY=VALUE``) is :mod:`baselines.training_config`'s, the run directory
(``--run-dir``, default ``runs/<algo>_<scenario>_s<seed>``), ``run.json``, resume and the
learning curve are the run layer's (:mod:`baselines.runs`), and the training itself is
the framework's module.

``--max-minutes 30`` bounds a run by wall time (then it is saved and compared as
usual); without ``--timesteps`` the wall time alone decides (the config's default
``timesteps`` does not cap it); SIGTERM (e.g. from ``timeout``) and Ctrl-C save a
checkpoint first, so ``--resume`` continues either.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from .algos import ON_POLICY, algo_names
from .cli import ArgumentParser, nonnegative_int, positive_float, positive_int, run
from .runs import FRAMEWORKS, framework_of_run, read_run_file
from .training_config import default_run_dir, framework_of_file, fresh_config, resume_config

#: SB3-only options, refused with --framework rllib.
SB3_ONLY = ("n_envs", "init_from_expert", "dagger")
#: RLlib-only options, refused with the SB3 framework.
RLLIB_ONLY = ("num_env_runners",)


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


def framework_of(args: argparse.Namespace) -> str:
    """``sb3`` or ``rllib``: ``--framework``, else the resumed run's ``run.json``, else a
    ``--config`` file's ``framework`` key, else ``sb3``.

    Raises:
        ValueError: ``--framework`` contradicts the run being resumed.
    """
    framework = args.framework
    if args.resume and args.run_dir:
        trained = framework_of_run(read_run_file(args.run_dir))
        if framework is not None and framework != trained:
            raise ValueError(f"--framework: the run in {args.run_dir} was trained with "
                             f"{trained!r}, not {framework!r}")
        framework = trained
    elif framework is None and args.config:
        framework = framework_of_file(args.config)
    return framework or "sb3"


def _given(args: argparse.Namespace, names: Sequence[str]) -> list[str]:
    return [k for k in names if getattr(args, k, None) not in (None, False, [])]


def _main(args: argparse.Namespace) -> int:
    framework = framework_of(args)
    if framework == "rllib":
        given = _given(args, SB3_ONLY)
        if given:
            raise ValueError(f"--{given[0].replace('_', '-')}: not available with --framework "
                             "rllib (SB3 only)")
        from .policies import import_ray

        import_ray()  # fail before anything is written
    elif _given(args, RLLIB_ONLY):
        raise ValueError("--num-env-runners: only with --framework rllib")
    if args.resume:
        cfg, info = resume_config(args)
        init = bool(info.get("init_from_expert"))
    else:
        cfg, info = fresh_config(args, framework), {}
        init = bool(getattr(args, "init_from_expert", False))
    run_dir = args.run_dir or default_run_dir(cfg, init)
    max_seconds = None if args.max_minutes is None else 60.0 * args.max_minutes
    common: dict[str, Any] = {"resume": args.resume, "progress": not args.no_progress,
                              "verbose": args.verbose, "max_seconds": max_seconds}
    if framework == "rllib":
        from .rllib_train import train as train_rllib

        runners = args.num_env_runners
        if runners is None:
            runners = int(info.get("num_env_runners", cfg["num_env_runners"]))
        train_rllib(cfg, run_dir, num_env_runners=runners, **common)
        return 0
    from .sb3_train import model_kwargs
    from .sb3_train import train as train_sb3

    if not args.resume:
        if init and cfg["algo"] == "bc":
            raise ValueError("--init-from-expert: bc already is behaviour cloning")
        model_kwargs(cfg, 1)  # fail early on bad hyperparameters
        if init and cfg["algo"] not in ON_POLICY:
            print(f"note: --init-from-expert with {cfg['algo']} clones only the actor; its "
                  "critic starts untrained", file=sys.stderr)
    train_sb3(cfg, run_dir, init_from_expert=init and not args.resume, **common)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (2 with a one-line ``error:`` for bad input)."""
    return run(_main, build_parser(), argv)


if __name__ == "__main__":
    _sigterm_as_interrupt()
    sys.exit(main())
