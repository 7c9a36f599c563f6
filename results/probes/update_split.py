"""Time SB3's rollouts and updates inside a ``baselines.train`` run (issue 18, item 1).

    python results/probes/update_split.py --algo ppo \
        --config baselines/configs/ppo_robust.yaml --max-minutes 2 --eval-episodes 0 \
        --no-progress --run-dir /tmp/split

takes the same arguments as ``python -m baselines.train`` and prints, when the run ends,
the seconds spent in ``OnPolicyAlgorithm.collect_rollouts`` and in ``PPO.train`` and the
number of updates. Run it with one thread (``OMP_NUM_THREADS=1``), as the rows trained.
"""

from __future__ import annotations

import atexit
import runpy
import sys
import time

from stable_baselines3 import PPO
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

seconds = {"collect_rollouts": 0.0, "train": 0.0}
updates = 0
_collect, _train = OnPolicyAlgorithm.collect_rollouts, PPO.train


def _timed_collect(self, *args, **kwargs):
    start = time.perf_counter()
    try:
        return _collect(self, *args, **kwargs)
    finally:
        seconds["collect_rollouts"] += time.perf_counter() - start


def _timed_train(self, *args, **kwargs):
    global updates
    start = time.perf_counter()
    try:
        return _train(self, *args, **kwargs)
    finally:
        seconds["train"] += time.perf_counter() - start
        updates += 1


def _report() -> None:
    total = sum(seconds.values()) or 1.0
    print(f"collect_rollouts {seconds['collect_rollouts']:.1f} s "
          f"({100 * seconds['collect_rollouts'] / total:.0f} %), train {seconds['train']:.1f} s "
          f"({100 * seconds['train'] / total:.0f} %), {updates} updates", flush=True)


if __name__ == "__main__":
    OnPolicyAlgorithm.collect_rollouts = _timed_collect
    PPO.train = _timed_train
    atexit.register(_report)
    sys.argv = ["baselines.train", *sys.argv[1:]]
    runpy.run_module("baselines.train", run_name="__main__")
