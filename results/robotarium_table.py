"""The expert (Algorithm III.1) and the learned runs of results/robotarium/ under the
Robotarium preset, with and without the barrier certificate, on both splits: finish rate,
tail tracking error, time to finish, the share of episodes with contact and the
violations as rps counts them (formation_envs.metrics).

    python results/robotarium_table.py [--episodes 10] [--out results/robotarium]

The expert runs on every scenario (``procedural``: a fresh task per episode, drawn by the
preset's refitted generator); a learned run on its own scenario. Writes
``table.json`` (every row's aggregate, the settings, the wall time) and ``table.md`` (the
table the README quotes). Seeds are 1000 + episode, as in results/regenerate.sh.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import time

from baselines.evaluate import evaluate
from baselines.runs import read_run_file
from formation_envs import scenarios
from formation_envs.metrics import VIOLATION_METRICS

SEED = 1000
ROOT = os.path.dirname(os.path.abspath(__file__))


def _rows(episodes: int) -> list[dict]:
    jobs = [("expert", name) for name in scenarios.names()]
    for run_json in sorted(glob.glob(os.path.join(ROOT, "robotarium", "*", "run.json"))):
        run = os.path.dirname(run_json)
        jobs.append((os.path.relpath(run, os.path.dirname(ROOT)),
                     read_run_file(run)["scenario"]))
    rows = []
    for policy, name in jobs:
        for split in ("train", "test"):
            for safety in ("none", "barrier"):
                start = time.perf_counter()
                _, result, _ = evaluate(name, policy, episodes=episodes, seed=SEED, split=split,
                                        overrides={"preset": "robotarium", "safety": safety})
                agg = result["aggregate"]
                per = result["per_episode"]
                rows.append({
                    "policy": policy, "scenario": name, "split": split, "safety": safety,
                    "episodes": episodes,
                    **{k: agg[k]["mean"] for k in ("finish_rate", "tail_tracking_error",
                                                   "time_to_finish", "contact_share",
                                                   "control_effort")},
                    "tail_tracking_error_max": max(ep["tail_tracking_error"] for ep in per),
                    **{v: int(sum(ep[v] for ep in per)) for v in VIOLATION_METRICS},
                    "wall_s": time.perf_counter() - start,
                })
                r = rows[-1]
                print(f"{policy:40s} {name:20s} {split:5s} {safety:8s} finish "
                      f"{r['finish_rate']:.2f} tail {r['tail_tracking_error']:.4f} m", flush=True)
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| policy | scenario | split | barrier | finish | tail mean / max [m] | time to "
             "finish [s] | contact share | boundary / collision / actuator |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t = "n/a" if r["time_to_finish"] is None else f"{r['time_to_finish']:.1f}"
        lines.append(
            f"| {r['policy']} | {r['scenario']} | {r['split']} | "
            f"{'on' if r['safety'] == 'barrier' else 'off'} | {r['finish_rate']:.2f} | "
            f"{r['tail_tracking_error']:.3f} / {r['tail_tracking_error_max']:.3f} | {t} | "
            f"{r['contact_share']:.2f} | {r['boundary_violations']} / "
            f"{r['collision_violations']} / {r['actuator_violations']} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", default=os.path.join(ROOT, "robotarium"))
    args = parser.parse_args()
    start = time.perf_counter()
    rows = _rows(args.episodes)
    os.makedirs(args.out, exist_ok=True)
    doc = {"seeds": [SEED, SEED + args.episodes - 1], "wall_s": time.perf_counter() - start,
           "rows": rows}
    with open(os.path.join(args.out, "table.json"), "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    with open(os.path.join(args.out, "table.md"), "w", encoding="utf-8") as fh:
        fh.write(markdown(rows))
    print(markdown(rows))


if __name__ == "__main__":
    main()
