"""The expert (Algorithm III.1) on every fixed scenario under the Robotarium preset, with
and without the barrier certificate, on both splits: finish rate, tail tracking error,
time to finish and the violations as rps counts them (formation_envs.metrics).

    python results/robotarium_expert.py [--episodes 10] [--out results/robotarium]

Writes ``expert.json`` (every episode's metrics, the settings, the wall time) and
``expert.md`` (the table the README quotes). Seeds are 1000 + episode, as in
results/regenerate.sh.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from formation_envs import scenarios
from formation_envs.metrics import VIOLATION_METRICS, episode_metrics
from formation_envs.rollout import simulate

SEED = 1000


def run(episodes: int) -> dict:
    rows = []
    for name in (n for n in scenarios.names() if n != "procedural"):
        for split in ("train", "test"):
            for safety in ("none", "barrier"):
                cfg = scenarios.get(name, split=split, preset="robotarium", safety=safety)
                start = time.perf_counter()
                mets = []
                for k in range(episodes):
                    traj = simulate(cfg, seed=SEED + k)
                    mets.append(episode_metrics(traj.arrays(), cfg, traj.terminated_at))
                finish = [m["time_to_finish"] for m in mets if m["time_to_finish"] is not None]
                rows.append({
                    "scenario": name, "split": split, "safety": safety, "m": cfg.m,
                    "episodes": episodes,
                    "finish_rate": len(finish) / episodes,
                    "tail_tracking_error_mean": float(np.mean(
                        [m["tail_tracking_error"] for m in mets])),
                    "tail_tracking_error_max": float(np.max(
                        [m["tail_tracking_error"] for m in mets])),
                    "time_to_finish_mean": float(np.mean(finish)) if finish else None,
                    "min_robot_separation": float(np.min(
                        [m["min_robot_separation"] for m in mets])),
                    **{v: int(sum(m[v] for m in mets)) for v in VIOLATION_METRICS},
                    "wall_s": time.perf_counter() - start,
                    "per_episode": mets,
                })
                print(f"{name:20s} {split:5s} {safety:8s} finish {rows[-1]['finish_rate']:.2f} "
                      f"tail {rows[-1]['tail_tracking_error_mean']:.4f} m", flush=True)
    return {"seeds": [SEED, SEED + episodes - 1], "python": platform.python_version(),
            "rows": rows}


def markdown(result: dict) -> str:
    lines = ["| scenario | m | split | barrier | finish | tail mean / max [m] | time to "
             "finish [s] | min separation [m] | boundary / collision / actuator |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        t = "n/a" if r["time_to_finish_mean"] is None else f"{r['time_to_finish_mean']:.1f}"
        lines.append(
            f"| {r['scenario']} | {r['m']} | {r['split']} | {'on' if r['safety'] == 'barrier' else 'off'} "
            f"| {r['finish_rate']:.2f} | {r['tail_tracking_error_mean']:.3f} / "
            f"{r['tail_tracking_error_max']:.3f} | {t} | {r['min_robot_separation']:.3f} | "
            f"{r['boundary_violations']} / {r['collision_violations']} / "
            f"{r['actuator_violations']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", default=os.path.join("results", "robotarium"))
    args = parser.parse_args()
    result = run(args.episodes)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "expert.json"), "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=1)
    with open(os.path.join(args.out, "expert.md"), "w", encoding="utf-8") as fh:
        fh.write(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
