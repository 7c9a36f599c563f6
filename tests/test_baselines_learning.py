"""Learning actually happens (slow; run with ``-m slow``): behaviour cloning with the shipped
config matches the expert, and PPO from scratch learns to finish the triangle."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from baselines import train

pytestmark = pytest.mark.slow


def _comparison(run):
    doc = json.loads((run / "comparison.json").read_text())
    model = doc["labels"][1]
    return {name: (row["expert"]["mean"], row[model]["mean"]) for name, row in doc["table"].items()}


def test_bc_with_the_shipped_config_matches_the_expert_around_the_obstacle(tmp_path):
    run = tmp_path / "bc"
    assert train.main(["--algo", "bc", "--scenario", "triangle_obstacle", "--run-dir", str(run),
                       "--eval-episodes", "10", "--no-progress"]) == 0
    table = _comparison(run)
    expert, bc = table["mean_tracking_error"]
    assert bc < 1.5 * expert
    assert table["finish_rate"][1] == 1.0 and table["obstacle_collisions"][1] == 0


def test_ppo_from_scratch_learns_the_triangle(tmp_path):
    run = tmp_path / "ppo"
    assert train.main(["--algo", "ppo", "--timesteps", "2500000", "--run-dir", str(run),
                       "--eval-episodes", "10", "--no-progress"]) == 0
    table = _comparison(run)
    assert table["finish_rate"][1] == 1.0
    expert, ppo = table["mean_tracking_error"]
    assert ppo < 2.0 * expert
