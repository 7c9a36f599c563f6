"""Tianshou 2.x (examples/tianshou_ppo.py): single-agent PPO on ``FormationEnvs/Triangle-v1``.

Tianshou is not in the dev extra (it pulls numba, pandas and h5py and pins filelock<4):
this runs where it is installed (docs/clients.md) and skips elsewhere.

Oracles: Tianshou's own counters against the requested budget, and the reward bounds the
config documents (``RewardWeights.bounds()``: every step's reward per robot, hence the
robots' mean, lies in ``[low, high]``), which bound any episode's return by
``max_cycles * low`` and ``max_cycles * high``.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("tianshou")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "tianshou_ppo.py"


def _example():
    spec = importlib.util.spec_from_file_location("tianshou_ppo", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_tianshou_ppo_trains_and_test_returns_respect_the_reward_bounds():
    max_cycles, steps = 40, 400
    _algo, stats, env = _example().train("Triangle", epochs=1, steps_per_epoch=steps, n_envs=2,
                                          max_cycles=max_cycles, seed=0)
    assert stats.train_step == steps and stats.update_step >= 1
    low, high = env.unwrapped.config.rewards.bounds()
    assert math.isfinite(stats.best_reward)
    assert max_cycles * low <= stats.best_reward <= max_cycles * high
    assert stats.test_episode >= 2
