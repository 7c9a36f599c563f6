"""One policy on every scenario: the runs of results/procedural/<row>_s* (trained on
freshly drawn ``procedural`` tasks; ``--row generalist``, the default, or
``generalist_mix``, trained on every team size from 3 to 9) evaluated zero-shot on every
scenario's split, beside the expert on the same episodes (issue 18, item 3).

    python results/generalist_table.py [--row generalist] [--episodes 20] [--split test]
        [--dir results/procedural] [--out results/procedural] [--barrier] [--seed 1000]
        [--scenarios triangle_obstacle,column_obstacles] [--procedural-sizes 3,4,5,6,7,8,9]

Every policy, the expert included, runs with the observation layout the runs were trained
with (``observation.n_neighbors = 8`` with ``neighbor_mask``, ``n_obstacles = 3``: one
vector for 2 to 9 robots and 0 to 3 obstacles; the expert reads only its own slots, so the
padding does not change it). Seeds are 1000 + episode, as in results/regenerate.sh
(``--seed S``: S + episode, written as ``<row>_<split>_seed<S>.*``, for a check on episodes
the runs' own evaluations never saw; ``--procedural-sizes``: ``procedural`` at those team
sizes too, in ``<row>_<split>..._sizes.*``). Writes ``<row>_<split>.json`` (every cell's
aggregate, the settings, the wall time) and ``<row>_<split>.md`` (the table
results/README.md quotes).

``--barrier`` runs every policy, the expert included, through the barrier certificate
with its obstacle rows (:data:`BARRIER`: ``safety="barrier"``, ``barrier.obstacles``, a
magnitude limit above the scenarios' speeds) and writes ``<row>_<split>_barrier.*``.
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
           "control_effort", "min_obstacle_clearance")
#: ``--barrier``: the certificate keeps every robot 0.02 m off every obstacle's edge (and
#: the robots' centres 0.12 m apart); its 2.5 m/s point-speed clamp lies above what the
#: scenarios' robots reach (v_max 2 m/s), so it does not slow them; its disturbance bound,
#: 0.05 m/s, covers the test split's 0.02 m/s drift plus 1.5 sigma of its speed noise
#: (without it a robot held at an obstacle by the filter creeps in with the drift).
BARRIER = {"safety": "barrier",
           "barrier": {"obstacles": True, "magnitude_limit": 2.5, "obstacle_margin": 0.02,
                       "disturbance_bound": 0.05}}


def _cell(name: str, policy: str, episodes: int, split: str,
          overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    start = time.perf_counter()
    _, result, _ = evaluate(name, policy, episodes=episodes, seed=seed, split=split,
                            overrides=overrides)
    agg = result["aggregate"]
    per = result["per_episode"]
    return {**{k: agg[k]["mean"] for k in METRICS},
            "min_robot_separation": min(ep["min_robot_separation"] for ep in per),
            "wall_s": time.perf_counter() - start}


def rows(episodes: int, split: str, row: str = "generalist",
         folder: str = os.path.join(ROOT, "procedural"), extra: dict[str, Any] | None = None,
         seed: int = SEED, names: list[str] | None = None, sizes: list[int] | None = None
         ) -> tuple[list[str], list[dict[str, Any]]]:
    """Every scenario of ``names`` (default: all), then ``procedural`` with
    ``procedural.m`` at each of ``sizes``: one row each, the expert and every run."""
    extra = extra or {}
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
    cases = [(name, scenarios.get(name).m, {}) for name in (scenarios.names() if names is None else names)]
    cases += [("procedural", m, {"procedural": {"m": m}}) for m in sizes or ()]
    for name, m, team in cases:
        overrides = {"observation": observation, **extra, **team}
        row = {"scenario": name, "m": m,
               "expert": _cell(name, "expert", episodes, split, overrides, seed)}
        for label, run in zip(labels, runs, strict=True):
            row[label] = _cell(name, run, episodes, split, overrides, seed)
        out.append(row)
        cells = " ".join(f"{row[k]['finish_rate']:.2f}/{row[k]['tail_tracking_error']:.3f}"
                         for k in ["expert", *labels])
        print(f"{name:22s} m={m} finish/tail: {cells}", flush=True)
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
    parser.add_argument("--barrier", action="store_true",
                        help="every policy through the barrier certificate with obstacle rows")
    parser.add_argument("--seed", type=int, default=SEED,
                        help=f"episode e uses seed SEED + e (default {SEED})")
    parser.add_argument("--scenarios", type=lambda s: [n for n in s.split(",") if n],
                        default=None, help="comma-separated scenario names (default: every "
                        "scenario; '' for none, with --procedural-sizes)")
    parser.add_argument("--procedural-sizes", type=lambda s: [int(m) for m in s.split(",")],
                        default=None, help="also procedural with procedural.m at each of "
                        "these comma-separated team sizes (e.g. 3,4,5,6,7,8,9)")
    args = parser.parse_args()
    unknown = sorted(set(args.scenarios or ()) - set(scenarios.names()))
    if unknown:
        parser.error(f"--scenarios: unknown {unknown}; allowed: {list(scenarios.names())}")
    start = time.perf_counter()
    extra = BARRIER if args.barrier else {}
    labels, table = rows(args.episodes, args.split, args.row, args.dir, extra, args.seed,
                         args.scenarios, args.procedural_sizes)
    doc = {"split": args.split, "seeds": [args.seed, args.seed + args.episodes - 1],
           "runs": labels,
           "overrides": extra, "wall_s": time.perf_counter() - start, "rows": table}
    os.makedirs(args.out, exist_ok=True)
    stem = (f"{args.row}_{args.split}" + ("_barrier" if args.barrier else "")
            + (f"_seed{args.seed}" if args.seed != SEED else "")
            + ("_sizes" if args.procedural_sizes else ""))
    with open(os.path.join(args.out, f"{stem}.json"), "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    text = markdown(labels, table)
    with open(os.path.join(args.out, f"{stem}.md"), "w", encoding="utf-8") as fh:
        fh.write(text)
    print(text)


if __name__ == "__main__":
    main()
