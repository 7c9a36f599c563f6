#!/usr/bin/env python
"""Env-steps/s through TorchRL's wrappers beside the plain envs (``triangle``, m = 3).

Alternates, in one process, ``--reps`` timed runs of ``--steps`` steps each of

1. the plain PettingZoo ParallelEnv (zero actions),
2. TorchRL ``PettingZooWrapper(parallel_env(...)).rollout(steps)`` (random actions from
   the spec, what an untrained collector does),
3. the plain Gymnasium env, and
4. TorchRL ``GymWrapper(gym.make("FormationEnvs/Triangle-v1")).rollout(steps)`` (the
   class under ``GymEnv``),

with episodes long enough never to end inside a run, and prints the medians.

Usage::

    python benchmarks/bench_torchrl.py [--steps 500] [--reps 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import gymnasium as gym
import numpy as np
import torch
from torchrl.envs import GymWrapper, PettingZooWrapper

import formation_envs

LONG = 10**6  # max_cycles: no episode ends during a timed run


def _rate(fn, steps: int) -> float:
    t0 = time.perf_counter()
    fn(steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--reps", type=int, default=3)
    args = p.parse_args()
    warnings.filterwarnings("ignore")
    torch.set_num_threads(1)

    par = formation_envs.parallel_env("triangle", max_cycles=LONG)
    par.reset(seed=0)
    zeros = {a: np.zeros(2, np.float32) for a in par.possible_agents}
    single = gym.make("FormationEnvs/Triangle-v1", max_cycles=LONG)
    single.reset(seed=0)
    zero = np.zeros(single.action_space.shape, np.float32)
    trl_par = PettingZooWrapper(formation_envs.parallel_env("triangle", max_cycles=LONG), seed=0)
    trl_gym = GymWrapper(gym.make("FormationEnvs/Triangle-v1", max_cycles=LONG))

    def plain_par(n):
        for _ in range(n):
            par.step(zeros)

    def plain_gym(n):
        for _ in range(n):
            single.step(zero)

    cases = {
        "PettingZoo ParallelEnv": plain_par,
        "TorchRL PettingZooWrapper rollout": lambda n: trl_par.rollout(n, break_when_any_done=False),
        "Gymnasium env (gym.make)": plain_gym,
        "TorchRL GymWrapper rollout": lambda n: trl_gym.rollout(n, break_when_any_done=False),
    }
    for fn in cases.values():
        fn(20)  # warm-up
    rates: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.reps):
        for name, fn in cases.items():
            rates[name].append(_rate(fn, args.steps))
    print(f"{'what':<36} env-steps/s (median of {args.reps} x {args.steps} steps)")
    for name, r in rates.items():
        print(f"{name:<36} {statistics.median(r):>8,.0f}")


if __name__ == "__main__":
    main()
