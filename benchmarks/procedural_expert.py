"""The expert (Algorithm III.1) on the ``procedural`` scenario: finish and collision rates.

Runs ``--draws`` episodes per split (episode ``k`` seeded ``k``: its task is the one
``scenarios.get("procedural", split=...)`` draws from seed ``k`` in every view) through
the package's rollout loop and prints, per split:

* the finish rate: the leader reached the end of its path before ``max_cycles``;
* the collision rate: a robot overlapped an obstacle or another robot at some step;
* the smallest obstacle clearance and robot gap seen, and the generator's rejections;
* with ``--preset robotarium``: the episodes with any violation as ``rps`` counts them
  (boundary, collision, actuator: :func:`~formation_envs.metrics.rps_violations`), with the
  preset's barrier on (its default) or off (``--safety none``);
* optionally (``--speed``) the simulator's env-steps/s at batch 1 and 64 (expert + step).

Usage::

    python benchmarks/procedural_expert.py --draws 500
    python benchmarks/procedural_expert.py --draws 50 --speed
    python benchmarks/procedural_expert.py --draws 200 --preset robotarium
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.metrics import VIOLATION_METRICS, episode_metrics
from formation_envs.rollout import record_episodes
from formation_envs.sim import make_sim


class Expert:
    """Algorithm III.1 in physical units, for the rollout loop (its ``controls``, or
    called as ``fn(sim, obs, active)``)."""

    def __init__(self, config) -> None:
        self._policy = ExpertPolicy(config)

    def controls(self, observations: np.ndarray) -> np.ndarray:
        return self._policy.controls(observations)

    def __call__(self, sim, observations: np.ndarray, active: np.ndarray) -> np.ndarray:
        return self.controls(observations)


def evaluate(split: str, draws: int, batch: int = 100, m: int | None = None,
             preset: str | None = None, safety: str | None = None) -> dict[str, object]:
    """Finish/collision statistics of the expert over ``draws`` seeded tasks of ``split``
    (with ``preset``: also the episodes with any rps violation)."""
    over: dict[str, object] = {} if m is None else {"procedural": {"m": m}}
    if safety is not None:
        over["safety"] = safety
    config = scenarios.get("procedural", split=split, preset=preset, **over)
    finished, collided, clearance, gap, failures = [], [], [], [], []
    violated = []
    rejections = []
    for start in range(0, draws, batch):
        seeds = list(range(start, min(draws, start + batch)))
        holder: dict[str, object] = {}
        rec = record_episodes(config, Expert(config), seeds,
                              hook=lambda sim, *_, holder=holder: holder.setdefault("sim", sim))
        sim = holder["sim"]
        rejections += [p.rejections for p in sim.task_params]
        clear = rec.arrays.get("clearance")
        sep = rec.arrays["separation"] - 2.0 * config.robot_radius
        for k, seed in enumerate(seeds):
            c = np.inf if clear is None else float(np.nanmin(clear[k]))
            g = float(np.nanmin(sep[k]))
            done = bool(rec.terminated_at[k] >= 0)
            hit = c < 0.0 or g < 0.0
            if preset is not None:
                traj = rec.trajectory(k)
                met = episode_metrics(traj.arrays(), traj.config, traj.terminated_at)
                bad = any(met[name] for name in VIOLATION_METRICS)
                violated.append(bad)
                hit = hit or bad
            finished.append(done)
            collided.append(hit)
            clearance.append(c)
            gap.append(g)
            if hit or not done:
                failures.append((seed, sim.task_params[k], done, c, g))
    return {
        "split": split, "draws": draws,
        "finish_rate": float(np.mean(finished)), "collision_rate": float(np.mean(collided)),
        "min_clearance": float(np.min(clearance)), "min_robot_gap": float(np.min(gap)),
        "mean_rejections": float(np.mean(rejections)), "max_rejections": int(np.max(rejections)),
        "violation_rate": float(np.mean(violated)) if violated else None,
        "failures": failures,
    }


def speed(batch: int, steps: int = 200, split: str = "train") -> float:
    """Env-steps/s of expert + step at ``batch`` envs (resets excluded)."""
    sim = make_sim(scenarios.get("procedural", split=split), num_envs=batch, seed=0)
    sim.max_cycles = 10**9
    for _ in range(5):
        sim.step(ExpertPolicy(sim).controls(sim.observe()))
    t = time.perf_counter()
    for _ in range(steps):
        sim.step(ExpertPolicy(sim).controls(sim.observe()))
    return batch * steps / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=500)
    parser.add_argument("--batch", type=int, default=100)
    parser.add_argument("--m", type=int, default=None, help="robots (default: the spec's 4)")
    parser.add_argument("--split", choices=["train", "test", "both"], default="both")
    parser.add_argument("--speed", action="store_true", help="also time batch 1 and 64")
    parser.add_argument("--preset", default=None, help="a platform preset (robotarium)")
    parser.add_argument("--safety", default=None, choices=["none", "barrier"],
                        help="the safety filter (default: the scenario's or preset's)")
    args = parser.parse_args()
    splits = ["train", "test"] if args.split == "both" else [args.split]
    for split in splits:
        t = time.perf_counter()
        res = evaluate(split, args.draws, args.batch, args.m, args.preset, args.safety)
        print(f"{split}: {res['draws']} draws, finish rate {res['finish_rate']:.3f}, collision "
              f"rate {res['collision_rate']:.3f}, min obstacle clearance "
              f"{res['min_clearance']:.3f} m, min robot gap {res['min_robot_gap']:.3f} m, "
              f"rejections per draw {res['mean_rejections']:.2f} (max "
              f"{res['max_rejections']})"
              + ("" if res["violation_rate"] is None else
                 f", episodes with an rps violation {res['violation_rate']:.3f}")
              + f" [{time.perf_counter() - t:.0f} s]")
        for seed, params, done, c, g in res["failures"]:
            print(f"  seed {seed}: finished={done} clearance={c:.3f} gap={g:.3f} {params}")
    if args.speed:
        for b in (1, 64):
            print(f"ProceduralSim expert + step, B = {b}: {speed(b):,.0f} env-steps/s")


if __name__ == "__main__":
    main()
