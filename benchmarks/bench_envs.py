#!/usr/bin/env python
"""Throughput and start-up of the environments beside their peers, in one run.

Random actions are drawn up front; every figure is the median of ``--reps`` repeats of
about ``--seconds`` each. Printed, with the issue-10 targets:

1. the PettingZoo ParallelEnv (``triangle``, m = 3) and MPE2's ``simple_formation``
   parallel env, N = 3 (target: at least 5x);
2. the core step + observations (``FormationSim.step`` + ``observe(float32)``) at B = 1
   (target: at most 20 us) and at larger B, float64 and float32;
3. ``gymnasium.make_vec`` at B = 4096 with 1 and 2 numba threads, float64 and float32,
   beside VMAS ``navigation`` (3 agents, CPU) at B = 4096 with the same number of torch
   threads (targets: at least 10x VMAS, at least 2.5 M env-steps/s in float64);
   the issue-17 ratios (``make_vec`` over the core at B = 4096, the ParallelEnv step over
   the core's at B = 1) are paired: the two sides alternate in bursts in one process,
   each side's fastest burst, since this machine's speed drifts by up to 2x between
   separate processes minutes apart;
4. warm start: a fresh process doing ``import formation_envs``, ``parallel_env`` and the
   first ``reset()`` + ``step()`` with the compiled kernels cached (target: under 1 s),
   and with ``--cold`` the same with an empty numba cache (compiles every kernel).

The peers run in their own interpreter (``--peers-python``, default the
``.venv-peers`` beside this repository; see docs/performance.md), each in a
subprocess, like every measurement here: the environments never share a process
with torch. Make it with a current MPE2 (no pin)::

    python3 -m venv .venv-peers && .venv-peers/bin/pip install torch==2.13.0 \
        && .venv-peers/bin/pip install mpe2 vmas

MPE2 renamed the scenario: 1.1.x ships ``simple_formation_v1``, 1.2 ships
``simple_formation_v2`` only (its docstring: v2 reports success on the last
allowed cycle as termination, not truncation; with the default
``terminate_on_success=False``, which this script uses, the time limit behaves as
in v1). Figures taken with the two are labelled with the name that ran, so they are
not silently mixed. The script takes whichever is installed (v2 first); when neither
is, the MPE2 row fails with a message naming both (the other rows still run). The versions it
ran against (python, numba, numpy, gymnasium, pettingzoo, mpe2 and the scenario
name, vmas, torch), for this interpreter and the peers', are printed first and
written under ``"versions"`` in the ``--json`` file.

Usage::

    python benchmarks/bench_envs.py [--seconds 2] [--reps 3] [--json out.json] [--cold] [--quick]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

_T_NUMPY = time.perf_counter()
import numpy as np  # noqa: E402

#: Seconds this process spent importing numpy (counted in :func:`import_only`).
IMPORT_NUMPY_S = time.perf_counter() - _T_NUMPY

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DEFAULT_PEERS_PYTHON = os.path.join(ROOT, ".venv-peers", "bin", "python")
# MPE2's formation scenario, newest first: mpe2 >= 1.2 ships only v2, 1.1.x only v1
MPE2_FORMATION_NAMES = ("simple_formation_v2", "simple_formation_v1")
VERSION_PACKAGES = ("formation-envs", "numba", "numpy", "gymnasium", "pettingzoo", "mpe2",
                    "vmas", "torch")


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


# -- measurements (each runs in its own subprocess, see _run) ----------------------------------


def _parallel_stepper():
    """One ParallelEnv step of ``triangle`` per call, random actions (reset when it ends)."""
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

    return step


def bench_parallel(seconds: float) -> float:
    return _time_loop(_parallel_stepper(), 200, seconds)


def bench_parallel_over_core(seconds: float) -> float:
    """Time of a ParallelEnv step over the core's B = 1 step + observe, the two measured
    in alternating bursts of 2000 calls in this one process (``seconds`` in all), each
    side's fastest burst: a paired figure, unlike the two rows measured minutes apart in
    separate processes (this machine's speed drifts by up to 2x between them)."""
    return _paired(_parallel_stepper(), _core_stepper(1, "float64"), 2000, seconds)


def mpe2_formation():
    """``(name, module)`` of the installed MPE2 formation scenario, v2 before v1."""
    try:
        mpe2 = importlib.import_module("mpe2")
    except ModuleNotFoundError as e:
        if e.name != "mpe2":
            raise
        raise RuntimeError(f"mpe2 is not installed in {sys.executable} (need "
                           f"{' or '.join(MPE2_FORMATION_NAMES)}; pip install mpe2)") from None
    for name in MPE2_FORMATION_NAMES:
        try:
            return name, importlib.import_module(f"mpe2.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"mpe2.{name}":  # the scenario is there but a dependency is not
                raise
    raise RuntimeError(f"mpe2 {getattr(mpe2, '__version__', '?')} in {sys.executable} has "
                       f"neither {' nor '.join(MPE2_FORMATION_NAMES)} "
                       "(1.1.x has v1, 1.2 has v2)")


def bench_mpe2(seconds: float) -> float:
    _, scenario = mpe2_formation()
    env = scenario.parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [{a: rng.uniform(0, 1, env.action_space(a).shape).astype(np.float32)
             for a in env.agents} for _ in range(256)]
    k = [0]

    def step():
        env.step(pool[k[0] & 255])
        k[0] += 1
        if not env.agents:  # not reached with max_cycles = 10**9 and no early end
            env.reset()

    return _time_loop(step, 200, seconds)


def bench_vmas(seconds: float, batch: int, threads: int) -> float:
    import torch
    import vmas

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    env = vmas.make_env("navigation", num_envs=batch, device="cpu", continuous_actions=True,
                        seed=0, n_agents=3)
    env.reset()
    pool = [env.get_random_actions() for _ in range(16)]
    k = [0]

    def step():
        _, _, dones, _ = env.step(pool[k[0] & 15])
        k[0] += 1
        if dones.any():
            for j in dones.nonzero().flatten().tolist():
                env.reset_at(j)

    return batch * _time_loop(step, max(2, 2000 // batch), seconds)


def _core_stepper(batch: int, precision: str, scenario: str = "triangle"):
    """One core step + ``observe(float32)`` of ``batch`` envs per call, random controls."""
    import formation_envs as fe
    from formation_envs.sim import FormationSim

    cfg = fe.scenarios.get(scenario, precision=precision, max_cycles=10**9)
    sim = FormationSim(cfg, num_envs=batch, seed=0)
    pool = np.random.default_rng(0).uniform(-1, 1, (8, batch, cfg.m, 2)) * cfg.action_scale
    k = [0]

    def step():
        sim.step(pool[k[0] & 7])
        sim.observe(np.float32)
        k[0] += 1

    return step


def bench_core(seconds: float, batch: int, precision: str, scenario: str = "triangle") -> float:
    return batch * _time_loop(_core_stepper(batch, precision, scenario), max(5, 2000 // batch),
                              seconds)


def bench_reset(seconds: float, batch: int, scenario: str) -> float:
    """Seconds one ``reset()`` of all ``batch`` envs takes (procedural: ``batch`` fresh draws)."""
    import formation_envs as fe
    from formation_envs.sim import FormationSim

    sim = FormationSim(fe.scenarios.get(scenario, max_cycles=10**9), num_envs=batch, seed=0)
    return 1.0 / _time_loop(sim.reset, 1, seconds)


def _vector_stepper(batch: int, precision: str):
    """One ``gymnasium.make_vec`` step of ``batch`` ``triangle`` envs per call."""
    import gymnasium as gym

    import formation_envs  # noqa: F401

    envs = gym.make_vec("FormationEnvs/Triangle-v1", num_envs=batch, precision=precision)
    envs.reset(seed=0)
    pool = np.random.default_rng(0).uniform(-1, 1, (8, *envs.action_space.shape)).astype(
        np.float32)
    k = [0]

    def step():
        envs.step(pool[k[0] & 7])
        k[0] += 1

    return step


def bench_vector(seconds: float, batch: int, precision: str) -> float:
    return batch * _time_loop(_vector_stepper(batch, precision), max(5, 2000 // batch), seconds)


def _paired(a, b, calls: int, seconds: float) -> float:
    """Fastest burst of ``calls`` calls of ``a`` over that of ``b``, the two alternating
    in this one process for about ``seconds`` in all."""
    best = {a: float("inf"), b: float("inf")}
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or max(best.values()) == float("inf"):
        for step in (a, b):
            t0 = time.perf_counter()
            for _ in range(calls):
                step()
            best[step] = min(best[step], time.perf_counter() - t0)
    return best[a] / best[b]


def bench_vector_over_core(seconds: float, batch: int) -> float:
    """Throughput of ``make_vec`` over the core's step + observe at the same ``batch``
    (float64), paired: alternating bursts in one process (see
    :func:`bench_parallel_over_core`)."""
    calls = max(5, 2000 // batch)
    return _paired(_core_stepper(batch, "float64"), _vector_stepper(batch, "float64"), calls,
                   seconds)


def start_up() -> float:
    """Seconds from the interpreter's first line to the first step's return."""
    t0 = time.perf_counter()
    import formation_envs as fe

    env = fe.parallel_env("triangle")
    env.reset(seed=0)
    env.step({a: np.zeros(2, dtype=np.float32) for a in env.possible_agents})
    return time.perf_counter() - t0 + IMPORT_NUMPY_S


def import_only() -> float:
    """Seconds a process needs to import what every user of the package imports anyway
    (numpy, numba, gymnasium, pettingzoo): the yardstick of the start-up targets."""
    t0 = time.perf_counter()
    import gymnasium  # noqa: F401
    import numba  # noqa: F401
    import pettingzoo  # noqa: F401

    return time.perf_counter() - t0 + IMPORT_NUMPY_S


def numba_floor() -> float:
    """Seconds of :func:`import_only` plus what numba does once per process before it can run
    any cached kernel: it initialises its CPU target (type and lowering registries), and that
    imports scipy's BLAS bindings (numba's BLAS probe). No package whose kernels are cached
    numba code starts faster than this."""
    imports = import_only()
    from numba.core.registry import cpu_target

    t0 = time.perf_counter()
    cpu_target.target_context.refresh()
    return imports + time.perf_counter() - t0


def versions() -> str:
    """JSON of this interpreter's python and package versions (``None``: not installed),
    with the MPE2 formation scenario it would run (or why none)."""
    from importlib import metadata

    out = {"python": sys.version.split()[0], "executable": sys.executable}
    for pkg in VERSION_PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    if out["mpe2"] is not None:
        try:
            out["mpe2_formation_env"] = mpe2_formation()[0]
        except Exception as e:  # reported here; the mpe2 measurement fails with it again
            out["mpe2_formation_env"] = None
            out["mpe2_formation_error"] = f"{type(e).__name__}: {e}"
    return json.dumps(out)


MEASUREMENTS = {"parallel": bench_parallel, "parallel_over_core": bench_parallel_over_core,
                "vector_over_core": bench_vector_over_core,
                "mpe2": bench_mpe2, "vmas": bench_vmas,
                "core": bench_core, "reset": bench_reset, "vector": bench_vector,
                "start": start_up, "import": import_only, "numba_floor": numba_floor,
                "versions": versions}


def _run(python: str, name: str, *args, reps: int = 1, env: dict | None = None) -> float | None:
    """Median of ``reps`` runs of a measurement, each in a fresh ``python`` process."""
    values = []
    for _ in range(reps):
        out = subprocess.run([python, __file__, "--measure", name, *map(str, args)],
                             capture_output=True, text=True, env=env or os.environ.copy())
        if out.returncode != 0:
            print(f"  [{name} {args} failed: {out.stderr.strip().splitlines()[-1:]}]")
            return None
        values.append(float(out.stdout.strip().splitlines()[-1]))
    return statistics.median(values)


def _versions_of(python: str) -> dict | None:
    """:func:`versions` as seen by ``python`` (a subprocess), or ``None`` if it fails."""
    out = subprocess.run([python, __file__, "--measure", "versions"], capture_output=True,
                         text=True)
    if out.returncode != 0:
        print(f"  [versions of {python} failed: {out.stderr.strip().splitlines()[-1:]}]")
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def _versions_line(label: str, v: dict | None) -> str:
    if v is None:
        return f"versions ({label}): n/a"
    parts = [f"python {v['python']}"]
    for pkg in VERSION_PACKAGES:
        if v.get(pkg) is None:
            continue
        extra = ""
        if pkg == "mpe2":
            extra = f" ({v.get('mpe2_formation_env') or v.get('mpe2_formation_error')})"
        parts.append(f"{pkg} {v[pkg]}{extra}")
    missing = [pkg for pkg in VERSION_PACKAGES if v.get(pkg) is None]
    return (f"versions ({label}, {v['executable']}): {', '.join(parts)}"
            + (f"; not installed: {', '.join(missing)}" if missing else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    parser.add_argument("--reps", type=int, default=3, help="repeats (fresh processes)")
    parser.add_argument("--peers-python", default=DEFAULT_PEERS_PYTHON,
                        help="interpreter with mpe2 and vmas installed")
    parser.add_argument("--cold", action="store_true",
                        help="also measure a start with an empty numba cache (~1 min)")
    parser.add_argument("--json", help="also write the figures as JSON here")
    parser.add_argument("--quick", action="store_true", help="short run (0.3 s, 1 rep)")
    parser.add_argument("--measure", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        name, *rest = args.measure
        fn = MEASUREMENTS[name]
        values = [int(v) if v.isdigit() else (float(v) if v[0].isdigit() else v) for v in rest]
        print(fn(*values))
        return
    if args.quick:
        args.seconds, args.reps = 0.3, 1
    me, s, r = sys.executable, args.seconds, args.reps
    peers = args.peers_python if os.path.exists(args.peers_python) else None
    rows: list[tuple[str, int, int | str, float | None]] = []  # what, B, threads, env-steps/s

    def env_with_threads(n: int) -> dict:
        return dict(os.environ, NUMBA_NUM_THREADS=str(n), OMP_NUM_THREADS=str(n))

    print(f"machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; peers: "
          f"{peers or 'not found (--peers-python)'}")
    vers = {"ours": _versions_of(me), "peers": _versions_of(peers) if peers else None}
    print(_versions_line("ours", vers["ours"]))
    print(_versions_line("peers", vers["peers"]))
    formation = (vers["peers"] or {}).get("mpe2_formation_env") or "simple_formation"
    par = _run(me, "parallel", s, reps=r, env=env_with_threads(1))
    rows.append(("ParallelEnv triangle (PettingZoo)", 1, 1, par))
    par_over_core = _run(me, "parallel_over_core", 3 * s, reps=r, env=env_with_threads(1))
    mpe = _run(peers, "mpe2", s, reps=r) if peers else None
    rows.append((f"MPE2 {formation} parallel_env (peer)", 1, 1, mpe))
    for precision in ("float64", "float32"):
        for b in (1, 64, 1024, 4096):
            threads = 1 if b < 256 else 2
            rows.append((f"core step + observe, {precision}", b, threads,
                         _run(me, "core", s, b, precision, reps=r, env=env_with_threads(threads))))
    core4096_1 = _run(me, "core", s, 4096, "float64", reps=r, env=env_with_threads(1))
    rows.append(("core step + observe, float64", 4096, 1, core4096_1))
    # one simulator for every task (issue 17): procedural against a fixed 4-robot scenario
    tasks = {}
    for name in ("procedural", "column_obstacles"):
        tasks[name] = _run(me, "core", s, 1024, "float64", name, reps=r,
                           env=env_with_threads(2))
        rows.append((f"core step + observe, {name}", 1024, 2, tasks[name]))
    reset_s = _run(me, "reset", s, 1024, "procedural", reps=r, env=env_with_threads(2))
    vector, vmas, vector_over_core = {}, {}, {}
    for threads in (1, 2):
        vector_over_core[threads] = _run(me, "vector_over_core", 3 * s, 4096, reps=r,
                                         env=env_with_threads(threads))
        for precision in ("float64", "float32"):
            vector[threads, precision] = _run(me, "vector", s, 4096, precision, reps=r,
                                              env=env_with_threads(threads))
            rows.append((f"gymnasium.make_vec, {precision}", 4096, threads,
                         vector[threads, precision]))
        vmas[threads] = _run(peers, "vmas", s, 4096, threads, reps=r) if peers else None
        rows.append(("VMAS navigation, CPU (peer)", 4096, threads, vmas[threads]))
    warm = _run(me, "start", reps=max(r, 3))
    imports = _run(me, "import", reps=max(r, 3))
    floor = _run(me, "numba_floor", reps=max(r, 3))
    cold = None
    if args.cold:
        with tempfile.TemporaryDirectory() as cache:
            cold = _run(me, "start", env=dict(os.environ, NUMBA_CACHE_DIR=cache))

    print(f"\n{'what':46s} {'B':>5s} {'thr':>3s} {'env-steps/s':>14s} {'us/step':>10s}")
    for name, b, threads, eps in rows:
        if eps is None:
            print(f"{name:46s} {b:5d} {threads!s:>3s} {'-':>14s}")
        else:
            print(f"{name:46s} {b:5d} {threads!s:>3s} {eps:14,.0f} {b / eps * 1e6:10.1f}")
    print("\ntargets (issue 10):")
    core1 = next(e for n, b, _, e in rows if n == "core step + observe, float64" and b == 1)

    def verdict(ok: bool | None) -> str:
        return "n/a" if ok is None else ("met" if ok else "MISSED")

    ratio = par / mpe if par and mpe else None
    print(f"  ParallelEnv / MPE2: {ratio:.2f}x (target >= 5x): {verdict(ratio and ratio >= 5)}"
          if ratio else "  ParallelEnv / MPE2: n/a (no MPE2 figure)")
    us = 1e6 / core1 if core1 else None
    print(f"  core step + observe at B = 1: {us:.1f} us (target <= 20 us): "
          f"{verdict(us is not None and us <= 20)}")
    for threads in (1, 2):
        v64, peer = vector[threads, "float64"], vmas[threads]
        if v64 and peer:
            print(f"  make_vec B = 4096, {threads} thread(s): {v64 / peer:.1f}x VMAS navigation "
                  f"(target >= 10x): {verdict(v64 / peer >= 10)}")
    v2 = vector[2, "float64"]
    print(f"  make_vec B = 4096 float64, 2 threads: {v2 / 1e6:.2f} M env-steps/s "
          f"(target >= 2.5 M): {verdict(v2 >= 2.5e6)}" if v2 else "  make_vec: n/a")
    print(f"  warm import + make + first step: {warm:.2f} s (target < 1 s): "
          f"{verdict(warm < 1.0)}" if warm else "  warm start: n/a")
    if cold:
        print(f"  cold (empty numba cache) import + make + first step: {cold:.1f} s")
    print("\ntargets (issue 17):")
    proc, fixed = tasks["procedural"], tasks["column_obstacles"]
    if proc and fixed:
        print(f"  procedural / column_obstacles (m = 4) at B = 1024, 2 threads: {proc / fixed:.2f}x "
              f"(target >= 0.5x): {verdict(proc / fixed >= 0.5)}")
    if reset_s and proc:
        steps100 = 100 * 1024 / proc
        print(f"  reset of 1024 procedural envs (fresh draws): {reset_s * 1e3:.1f} ms, 100 steps "
              f"of that batch {steps100 * 1e3:.1f} ms: {reset_s / steps100:.2f}x (target <= 1x): "
              f"{verdict(reset_s <= steps100)}")
    core_by = {(b, t): e for n, b, t, e in rows if n == "core step + observe, float64"}
    for threads in (1, 2):
        v64, core, paired = vector[threads, "float64"], core_by.get((4096, threads)), \
            vector_over_core[threads]
        if paired:
            print(f"  make_vec / core at B = 4096, {threads} thread(s), paired in one process: "
                  f"{paired:.2f}x (target >= 0.8x): {verdict(paired >= 0.8)}")
        if v64 and core:
            print(f"    (the two rows above, measured apart: {v64 / core:.2f}x)")
    if par_over_core:
        print(f"  ParallelEnv step / core step + observe at B = 1, paired in one process: "
              f"{par_over_core:.2f}x the time (target <= 2x): {verdict(par_over_core <= 2.0)}")
    if par and core1:
        print(f"    (the two rows above, measured apart: {core1 / par:.2f}x, "
              f"{1e6 / par:.1f} vs {1e6 / core1:.1f} us)")
    if warm and imports:
        print(f"  warm start / import numpy+numba+gymnasium+pettingzoo ({imports:.2f} s): "
              f"{warm / imports:.2f}x (target <= 2x): {verdict(warm / imports <= 2.0)}")
        if floor:
            print(f"    of which numba's own start (CPU target + scipy BLAS probe, before any "
                  f"cached kernel runs): {floor - imports:.2f} s, so the floor is "
                  f"{floor / imports:.2f}x; formation_envs' own share {warm - floor:.2f} s")
    if cold and imports:
        print(f"  cold start / that import: {cold / imports:.1f}x (target <= 20x): "
              f"{verdict(cold / imports <= 20.0)}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"versions": vers, "rows": [{"what": n, "B": b, "threads": t, "env_steps_per_s": e}
                                for n, b, t, e in rows],
                       "warm_start_s": warm, "cold_start_s": cold, "import_only_s": imports,
                       "numba_floor_s": floor,
                       "procedural_reset_1024_s": reset_s,
                       "parallel_over_core_paired": par_over_core,
                       "vector_over_core_paired": {str(t): v for t, v in vector_over_core.items()},
                       "load_before": os.getloadavg()[0]}, fh, indent=2)


if __name__ == "__main__":
    main()
