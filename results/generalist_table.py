"""One policy on every scenario: the runs of results/procedural/<row>_s* (trained on
freshly drawn ``procedural`` tasks; ``--row generalist``, the default, or
``generalist_mix``, trained on every team size from 3 to 9) evaluated zero-shot on every
scenario's split, beside the expert on the same episodes (issue 18, item 3).

    python results/generalist_table.py [--row generalist] [--episodes 20] [--split test]
        [--dir results/procedural] [--out results/procedural]

Every policy, the expert included, runs with the observation layout the runs were trained
with (``observation.n_neighbors = 8`` with ``neighbor_mask``, ``n_obstacles = 3``: one
vector for 2 to 9 robots and 0 to 3 obstacles; the expert reads only its own slots, so the
padding does not change it). Seeds are 1000 + episode, as in results/regenerate.sh. Writes
``<row>_<split>.json`` (every cell's aggregate, the settings, the wall time) and
``<row>_<split>.md`` (the table results/README.md quotes).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import time
from typing import Any

from baselines.evaluate import evaluate
from baselines.runs import read_run_file
from formation_envs import scenarios

SEED = 1000
ROOT = os.path.dirname(os.path.abspath(__file__))
METRICS = ("finish_rate", "tail_tracking_error", "contact_share", "obstacle_collisions",
           "control_effort")


def _cell(name: str, policy: str, episodes: int, split: str,
          observation: dict[str, Any]) -> dict[str, Any]:
    start = time.perf_counter()
    _, result, _ = evaluate(name, policy, episodes=episodes, seed=SEED, split=split,
                            overrides={"observation": observation})
    agg = result["aggregate"]
    per = result["per_episode"]
    return {**{k: agg[k]["mean"] for k in METRICS},
            "min_robot_separation": min(ep["min_robot_separation"] for ep in per),
            "wall_s": time.perf_counter() - start}


def rows(episodes: int, split: str, row: str = "generalist",
         folder: str = os.path.join(ROOT, "procedural")
         ) -> tuple[list[str], list[dict[str, Any]]]:
    runs = []
    for path in sorted(glob.glob(os.path.join(folder, f"{row}_s*", "run.json"))):
        status = read_run_file(os.path.dirname(path)).get("status")
        if status in ("finished", "time_limit"):
            runs.append(os.path.dirname(path))
        else:  # still training (or stopped without a final model)
            print(f"skipped {os.path.dirname(path)}: status {status!r}", flush=True)
    if not runs:
        raise SystemExit(f"no {os.path.join(folder, row)}_s*/run.json: train them first")
    observation = read_run_file(runs[0])["overrides"]["observation"]
    labels = [os.path.relpath(r, os.path.dirname(ROOT)) for r in runs]
    out = []
    for name in scenarios.names():
        row = {"scenario": name, "m": scenarios.get(name).m,
               "expert": _cell(name, "expert", episodes, split, observation)}
        for label, run in zip(labels, runs, strict=True):
            row[label] = _cell(name, run, episodes, split, observation)
        out.append(row)
        cells = " ".join(f"{row[k]['finish_rate']:.2f}/{row[k]['tail_tracking_error']:.3f}"
                         for k in ["expert", *labels])
        print(f"{name:22s} m={row['m']} finish/tail: {cells}", flush=True)
    return labels, out


def markdown(labels: list[str], table: list[dict[str, Any]]) -> str:
    head = ["scenario", "m", "expert finish / tail [m]"]
    for label in labels:
        head.append(f"{os.path.basename(label)} finish / tail (x expert) / contact share")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table:
        e = row["expert"]
        cells = [row["scenario"], str(row["m"]),
                 f"{e['finish_rate']:.2f} / {e['tail_tracking_error']:.3f}"]
        for label in labels:
            r = row[label]
            ratio = r["tail_tracking_error"] / max(e["tail_tracking_error"], 1e-12)
            cells.append(f"{r['finish_rate']:.2f} / {r['tail_tracking_error']:.3f} "
                         f"({ratio:.2f}x) / {r['contact_share']:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--row", default="generalist", help="runs <dir>/<row>_s*")
    parser.add_argument("--dir", default=os.path.join(ROOT, "procedural"),
                        help="where the runs are (default results/procedural; probes: "
                             "results/probes)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--split", choices=("train", "test"), default="test")
    parser.add_argument("--out", default=os.path.join(ROOT, "procedural"))
    args = parser.parse_args()
    start = time.perf_counter()
    labels, table = rows(args.episodes, args.split, args.row, args.dir)
    doc = {"split": args.split, "seeds": [SEED, SEED + args.episodes - 1], "runs": labels,
           "wall_s": time.perf_counter() - start, "rows": table}
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, f"{args.row}_{args.split}.json"), "w",
              encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    text = markdown(labels, table)
    with open(os.path.join(args.out, f"{args.row}_{args.split}.md"), "w", encoding="utf-8") as fh:
        fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
