"""Which test-split condition makes a policy touch the obstacle on ``triangle_obstacle``.

``python results/contact_causes.py RUN_DIR [RUN_DIR ...]`` evaluates each run on the train
split, on the test split, and on the test split with one of its conditions taken away
(the sensor and actuation noise, the drift, the path's turn), on the results' episodes
(seeds 1000-1019), and prints per case the share of episodes with an obstacle contact
and, for the first episodes, the smallest clearance [m] and the robot that had it.
"""

from __future__ import annotations

import argparse

import numpy as np

from baselines.overrides import make_config
from baselines.policies import load_actor, policy_config
from formation_envs.rollout import record_episodes

#: (label, split, overrides): the test split with one condition removed at a time.
CASES = (
    ("train split", "train", {}),
    ("test split", "test", {}),
    ("test, no noise", "test", {"noise": {"position": 0.0, "heading": 0.0, "speed": 0.0,
                                          "turn_rate": 0.0}}),
    ("test, no drift", "test", {"disturbance": (0.0, 0.0)}),
    ("test, path not turned", "test", {"path": {"heading": 0.0}}),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="SB3 run directories trained on triangle_obstacle")
    parser.add_argument("--seed", type=int, default=1000, help="seed of episode 0")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--show", type=int, default=8, help="episodes listed per case")
    args = parser.parse_args()
    seeds = list(range(args.seed, args.seed + args.episodes))
    for run in args.runs:
        print(f"## {run}")
        for label, split, overrides in CASES:
            config = make_config("triangle_obstacle", {**overrides, "split": split})
            actor, info = load_actor(run, config)
            rec = record_episodes(policy_config(config, info), actor, seeds)
            clearance = rec.arrays["clearance"]  # (episodes, samples, robots), NaN past the end
            per_robot = np.nanmin(clearance, axis=1)
            smallest = per_robot.min(axis=1)
            robot = per_robot.argmin(axis=1)
            print(f"{label:24s} contact share {np.mean(smallest < 0):.2f}  smallest clearance "
                  f"{np.round(smallest[:args.show], 3).tolist()}  robot {robot[:args.show].tolist()}")


if __name__ == "__main__":
    main()
