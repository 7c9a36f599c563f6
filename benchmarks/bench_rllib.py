#!/usr/bin/env python
"""RLlib's sampling throughput on a formation scenario with 1 and 2 env runners.

Builds the multi-agent PPO of ``baselines.rllib_train`` (the shipped
``baselines/configs/rllib/ppo.yaml``, one shared policy) on a local Ray instance
and times the env runners alone: each runner samples ``--steps`` env steps with
the (untrained, stochastic) module, all runners in parallel, ``--reps`` times;
the median is printed as env-steps/s (and robot-steps/s = env-steps/s x m). No
learning happens while timing. Needs the rllib extra (``pip install
'formation-envs[rllib]'``, its own venv). Sampling in the main process
(``--runners 0``) can be timed too.

Usage::

    python benchmarks/bench_rllib.py [--runners 1 2] [--steps 4000] [--reps 3]
        [--scenario triangle] [--envs-per-runner 1 32] [--no-obs-filter] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def bench(scenario: str, runners: int, steps: int, reps: int, envs_per_runner: int = 1,
          obs_filter: bool = True) -> dict:
    """Median env-steps/s of ``runners`` env runners sampling ``steps`` env steps each."""
    from baselines import rllib_train as rt
    from baselines.overrides import make_config

    cfg = rt.load_config(rt.config_path("ppo"))
    cfg["scenario"] = scenario
    cfg["num_envs_per_env_runner"] = envs_per_runner
    cfg["obs_filter"] = obs_filter
    m = make_config(scenario, cfg["env"]).m
    algo = rt.ppo_config(cfg, runners, seed=0).build_algo()
    try:
        group = algo.env_runner_group

        def sample(n: int) -> int:
            if runners == 0:
                episodes = algo.env_runner.sample(num_timesteps=n, explore=True)
                return sum(e.env_steps() for e in episodes)
            counts = group.foreach_env_runner(
                lambda r: sum(e.env_steps() for e in r.sample(num_timesteps=n, explore=True)),
                local_env_runner=False)
            return int(sum(counts))

        sample(min(steps, 500))  # warm-up: env creation, first forward passes
        rates = []
        for _ in range(reps):
            t0 = time.perf_counter()
            n = sample(steps)
            rates.append(n / (time.perf_counter() - t0))
    finally:
        algo.stop()
    rate = statistics.median(rates)
    return {"scenario": scenario, "m": m, "env_runners": runners,
            "envs_per_env_runner": envs_per_runner, "obs_filter": obs_filter,
            "steps_per_runner": steps,
            "reps": reps, "env_steps_per_s": rate, "robot_steps_per_s": rate * m,
            "all_reps": rates}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runners", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=4000, help="env steps per runner per rep")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--scenario", default="triangle")
    parser.add_argument("--envs-per-runner", type=int, nargs="+", default=[32],
                        help="num_envs_per_env_runner (sub-envs each runner steps together)")
    parser.add_argument("--no-obs-filter", action="store_true",
                        help="without the MeanStdFilter connector (the shipped config has it)")
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args(argv)

    import logging

    import ray

    ray.init(address="local", num_cpus=max(max(args.runners), 1), include_dashboard=False,
             log_to_driver=False,
             logging_level=logging.ERROR)
    logging.getLogger("ray.rllib").setLevel(logging.ERROR)
    try:
        rows = [bench(args.scenario, n, args.steps, args.reps, k, not args.no_obs_filter)
                for k in args.envs_per_runner for n in args.runners]
    finally:
        ray.shutdown()
    print(f"RLlib {ray.__version__} sampling, {args.scenario}, observation filter "
          f"{'off' if args.no_obs_filter else 'on'}, {args.steps} env steps per runner, "
          f"median of {args.reps} (cpu_count {os.cpu_count()})")
    print(f"{'env runners':>11s} {'envs/runner':>11s} {'env-steps/s':>12s} {'robot-steps/s':>14s}")
    for row in rows:
        print(f"{row['env_runners']:>11d} {row['envs_per_env_runner']:>11d} "
              f"{row['env_steps_per_s']:>12.0f} {row['robot_steps_per_s']:>14.0f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"ray": ray.__version__, "python": platform.python_version(),
                       "cpu_count": os.cpu_count(), "rows": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
