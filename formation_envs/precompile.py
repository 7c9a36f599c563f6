"""Fill the numba cache for every kernel before first use: ``python -m formation_envs.precompile``.

This sits above the simulator, its views and the actors (it builds them to compile what
they call), so no lower layer imports it. CI runs it once before the parallel test
workers start, so that they only read the cache, as two processes at once (``--part 1``
and ``--part 2``: the float64 kernels, then the float32 ones and the rest), which
compile disjoint kernels and together fill the cache that one process would.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from . import dynamics, expert, formations, jit, paths, procedural, rewards, scenarios
from .actions import to_controls
from .actors import ExpertPolicy
from .sim import FormationSim

#: What each part of :func:`precompile` compiles: its precisions, and whether it takes the
#: rest (the procedural draw and the Python-facing functions).
PARTS: dict[int, tuple[tuple[str, ...], bool]] = {
    0: (("float64", "float32"), True), 1: (("float64",), False), 2: (("float32",), True)}


def precompile(part: int = 0) -> None:
    """Compile every kernel the simulator, its views and the Python-facing functions use
    (float64 and float32, serial and parallel), filling the cache: what CI runs before its
    parallel test workers (``python -m formation_envs.precompile``). ``part`` 1 or 2
    compiles one of two disjoint halves (:data:`PARTS`; 0: everything)."""
    precisions, rest = PARTS[part]
    with jit.compile_notice("every kernel" if part == 0 else f"kernels, part {part} of 2"):
        for precision in precisions:
            dtype = np.dtype(precision)
            cfg = scenarios.get("triangle_obstacle", precision=precision)
            for b in (1, jit.PARALLEL_MIN_ENVS):
                sim = FormationSim(cfg, num_envs=b, seed=0)
                for obs_dtype in (np.float32, np.float64):
                    obs = sim.observe(obs_dtype)
                    ExpertPolicy(cfg).controls(obs)
                result = sim.step(ExpertPolicy(cfg).controls(sim.observe()))
                result.robot_means()
                sim.reset(mask=np.arange(b) % 2 == 0)
                sim.metrics()
                _ = sim.derived
            cfg.path.evaluate(np.zeros(2, dtype=dtype))
            x = np.zeros((2, cfg.m, 2), dtype=dtype)
            cfg.formation.value_and_gradient(x)
            cfg.formation.hvp(x, x)
            dynamics.wrap_angle(np.zeros(2, dtype=dtype))
            dynamics.saturate(np.zeros((2, 2), dtype=dtype), 1.0, 1.0)
            rewards.robot_mean(np.zeros((2, 3), dtype=dtype))
        if not rest:
            return
        # the procedural draw (serial and parallel) and what rebuilds its configs
        template = scenarios.get("procedural")
        for b in (1, jit.PARALLEL_MIN_ENVS):
            sim = FormationSim(template, num_envs=b, seed=0)
            sim.step(ExpertPolicy(template).controls(sim.observe()))
            sim.reset(mask=np.arange(b) % 2 == 0)
            _ = sim.tasks[0], sim.task_params[0], sim.derived
        procedural.draw_task(template, np.random.default_rng(0))
        for path in (paths.StraightPath(), paths.SinePath(), paths.CirclePath(),
                     paths.LemniscatePath(), paths.WaypointPath()):
            procedural.max_curvature(path)
        for shape in formations.SHAPES:
            formations.shape_points(shape, 4, 1.0)
        formations.wedge(3, 1.0, 0.5)
        to_controls(np.zeros((2, cfg.m, 2)), cfg)
        dynamics.unicycle_step(np.zeros(3), np.zeros(2), 0.1)
        expert.smoothstep(np.zeros(3))
        expert.blended_bearing_rate(np.ones((2, 2)), np.ones((2, 2)), np.ones((2, 2)),
                                    np.ones((2, 2)), 0.1)
        zeros = np.zeros((1, 3))
        rewards.reward_terms(cfg.rewards, rho=zeros, formation_error=np.zeros(1),
                             progress=np.zeros(1), controls=np.zeros((1, 3, 2)),
                             previous_controls=np.zeros((1, 3, 2)), obstacle_gap=zeros,
                             robot_gap=None)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", type=int, choices=sorted(PARTS), default=0,
                        help="compile one of two disjoint halves (0: everything)")
    t0 = time.perf_counter()
    precompile(parser.parse_args().part)
    print(f"formation_envs: every kernel compiled or loaded from the cache in "
          f"{time.perf_counter() - t0:.1f} s")
