#!/usr/bin/env python
"""Throughput of the environments (random actions sampled up front, medians of repeats).

Prints env-steps/s and agent-steps/s for

1. the PettingZoo ParallelEnv (``triangle``, m = 3), and MPE2's ``simple_formation_v1``
   parallel env beside it when mpe2 is installed (the issue's 5x target is against it);
2. the batched simulator, a full step with observations (float32) and rewards (what the
   vector envs run), at B = 1, 64, 1024, 4096, in float64 and float32 precision
   (target: >= 1.5 M env-steps/s at B = 4096);
3. the Gymnasium vector env and the SB3 VecEnv (the latter in a subprocess, since
   importing torch changes numpy's allocator behaviour; see shared PERFORMANCE.md).

Usage::

    python benchmarks/bench_envs.py [--seconds 2] [--reps 3] [--json out.json] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np


def _time_loop(step, n_calls_hint: int, seconds: float) -> float:
    """Calls per second of ``step`` over about ``seconds``."""
    for _ in range(min(20, n_calls_hint)):
        step()
    n = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(n_calls_hint):
            step()
        n += n_calls_hint
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n / dt


def bench_parallel(seconds: float) -> float:
    import formation_envs as fe

    env = fe.parallel_env("triangle", max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [dict(zip(env.possible_agents, rng.uniform(-1, 1, (3, 2)).astype(np.float32),
                     strict=True)) for _ in range(256)]
    k = [0]

    def step():
        env.step(pool[k[0] & 255])
        k[0] += 1
        if not env.agents:
            env.reset()

    return _time_loop(step, 200, seconds)


def bench_mpe2(seconds: float) -> float | None:
    try:
        from mpe2 import simple_formation_v1
    except ImportError:
        return None
    env = simple_formation_v1.parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = []
    for _ in range(256):
        pool.append({a: rng.uniform(0, 1, env.action_space(a).shape).astype(np.float32)
                     for a in env.agents})
    k = [0]

    def step():
        env.step(pool[k[0] & 255])
        k[0] += 1

    return _time_loop(step, 200, seconds)


def bench_sim(batch: int, seconds: float, precision: str = "float64") -> float:
    import formation_envs as fe
    from formation_envs.sim import FormationSim

    cfg = fe.scenarios.get("triangle", precision=precision)
    sim = FormationSim(cfg, num_envs=batch, seed=0)
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, (8, batch, cfg.m, 2)) * cfg.action_scale
    k = [0]

    def step():
        result = sim.step(pool[k[0] & 7])
        sim.observe(np.float32)
        done = result.terminated | result.truncated
        if done.any():
            sim.reset(mask=done)
        k[0] += 1

    return _time_loop(step, max(5, 2000 // batch), seconds)


def bench_vector(batch: int, seconds: float, precision: str = "float64") -> float:
    import gymnasium as gym

    import formation_envs  # noqa: F401

    envs = gym.make_vec("FormationEnvs/Triangle-v1", num_envs=batch, precision=precision)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, (8, *envs.action_space.shape)).astype(np.float32)
    k = [0]

    def step():
        envs.step(pool[k[0] & 7])
        k[0] += 1

    return _time_loop(step, max(5, 2000 // batch), seconds)


def bench_sb3(batch: int, seconds: float) -> float:
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    venv = FormationSB3VecEnv("triangle", num_envs=batch, seed=0)
    venv.reset()
    rng = np.random.default_rng(0)
    pool = rng.uniform(-1, 1, (8, venv.num_envs, 2)).astype(np.float32)
    k = [0]

    def step():
        venv.step(pool[k[0] & 7])
        k[0] += 1

    return _time_loop(step, max(5, 2000 // batch), seconds)


def _median(fn, reps: int, *args) -> float:
    return statistics.median(fn(*args) for _ in range(reps))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--json", help="also write the figures as JSON here")
    parser.add_argument("--quick", action="store_true", help="short run (0.3 s, 1 rep)")
    parser.add_argument("--sb3-only", type=int, metavar="B", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.reps = 0.3, 1
    if args.sb3_only:
        print(json.dumps(_median(bench_sb3, args.reps, args.sb3_only, args.seconds)))
        return
    m = 3
    rows: list[tuple[str, int, float]] = []
    par = _median(bench_parallel, args.reps, args.seconds)
    rows.append(("ParallelEnv triangle (PettingZoo)", 1, par))
    mpe = _median(bench_mpe2, args.reps, args.seconds) if bench_mpe2(0.05) else None
    if mpe:
        rows.append(("MPE2 simple_formation_v1 (peer)", 1, mpe))
    for precision in ("float64", "float32"):
        for b in (1, 64, 1024, 4096):
            rate = _median(bench_sim, args.reps, b, args.seconds, precision)
            rows.append((f"FormationSim step + obs, {precision}", b, b * rate))
    for precision in ("float64", "float32"):
        for b in (64, 4096):
            rate = _median(bench_vector, args.reps, b, args.seconds, precision)
            rows.append((f"Gymnasium vector env, {precision}", b, b * rate))
    for b in (64, 1024):
        out = subprocess.run(
            [sys.executable, __file__, "--sb3-only", str(b), "--seconds", str(args.seconds),
             "--reps", str(args.reps)], capture_output=True, text=True, env=os.environ.copy())
        if out.returncode == 0:
            rows.append(("SB3 VecEnv (B*m rows, own process)", b, b * float(out.stdout.strip())))
        else:
            print("SB3 VecEnv benchmark skipped:", out.stderr.strip().splitlines()[-1:])
    print(f"{'what':42s} {'B':>5s} {'env-steps/s':>14s} {'agent-steps/s':>15s}")
    for name, b, eps in rows:
        print(f"{name:42s} {b:5d} {eps:14,.0f} {eps * m:15,.0f}")
    if mpe:
        print(f"\nParallelEnv / MPE2 simple_formation_v1: {par / mpe:.2f}x (target 5x)")
    big = next(eps for name, b, eps in rows if name.startswith("FormationSim") and b == 4096)
    print(f"FormationSim at B = 4096: {big / 1e6:.2f} M env-steps/s (target 1.5 M)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([{"what": n, "B": b, "env_steps_per_s": e} for n, b, e in rows], fh, indent=2)


if __name__ == "__main__":
    main()
