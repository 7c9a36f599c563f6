"""The expert (Algorithm III.1) on every fixed scenario's train and test split.

Prints a Markdown table (the README's "Expert on both splits"): 20 episodes per cell,
seeds 0-19, through the same rollout loop as ``python -m baselines.evaluate``::

    python benchmarks/expert_splits.py [--episodes 20]
"""

from __future__ import annotations

import argparse

from baselines.evaluate import evaluate
from formation_envs import scenarios

COLUMNS = ("tail_tracking_error", "finish_rate", "time_to_finish", "obstacle_collisions",
           "min_obstacle_clearance", "return")


def main() -> None:
    parser = argparse.ArgumentParser(prog="python benchmarks/expert_splits.py",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per scenario/split")
    args = parser.parse_args()
    print("| scenario | split | tail ρ [m] | finish rate | time [s] | collisions | "
          "min clearance [m] | return |")
    print("|---|---|---|---|---|---|---|---|")
    for name in scenarios.names():
        if name == "procedural":
            continue
        for split in ("train", "test"):
            _, result, _ = evaluate(name, "expert", episodes=args.episodes, seed=0, split=split)
            agg = result["aggregate"]
            cells = []
            for key in COLUMNS:
                mean = agg[key]["mean"]
                cells.append("–" if mean is None else f"{mean:.3g}")
            print(f"| {name} | {split} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
