"""Learning actually happens. In the default run: a short PPO run from the shipped config
(``baselines/configs/ppo.yaml``, no expert data) ends clearly above a random policy on the
same episodes. Slow (``-m slow``): behaviour cloning matches the expert, PPO from scratch
reaches it on the triangle, and ``ppo_robust.yaml`` meets issue 18's item 2 there on both
splits for a seed the committed rows did not use."""

from __future__ import annotations

import json
import os

import pytest

pytest.importorskip("stable_baselines3")

from baselines import train
from baselines.evaluate import evaluate
from baselines.training_config import CONFIG_DIR


def test_a_short_run_from_the_shipped_config_beats_random(tmp_path):
    """About a minute and a half of training on one core (1M robot-steps) with the shipped
    PPO hyperparameters, from the scenario's nominal starts (the shipped config draws starts
    as widely as the test split's, which takes a few minutes to pay off): the learned
    policy must have closed at least a quarter of the gap from a random policy to the
    expert, on the same 5 episodes. Measured: random -1152 per robot, the expert +98,
    the learned policy +31 (gSDE config; the plain-Gaussian config reached +147). The tail
    tracking error must close at least half of the gap as well."""
    run = tmp_path / "short"
    assert train.main(["--algo", "ppo", "--scenario", "triangle", "--timesteps", "1000000",
                       "--set", "init_heading_noise=0.1", "--set", "init_position_noise=0.05",
                       "--run-dir", str(run), "--eval-episodes", "0", "--no-progress"]) == 0
    aggregate = {spec: evaluate("triangle", spec, episodes=5, seed=77)[1]["aggregate"]
                 for spec in ("random", "expert", str(run))}
    score = {spec: agg["return"]["mean"] for spec, agg in aggregate.items()}
    gap = score["expert"] - score["random"]
    assert gap > 0
    assert score[str(run)] > score["random"] + 0.25 * gap, score
    # the paper's metric too: the tail tracking error closes at least half of the gap from
    # random's to the expert's (measured: random 2.82 m, expert 0.051 m, learned 0.036 m:
    # already below the expert's on these nominal starts)
    tail = {spec: agg["tail_tracking_error"]["mean"] for spec, agg in aggregate.items()}
    assert tail[str(run)] < tail["random"] - 0.5 * (tail["random"] - tail["expert"]), tail


def _comparison(run):
    doc = json.loads((run / "comparison.json").read_text())
    model = doc["labels"][1]
    return {name: (row["expert"]["mean"], row[model]["mean"]) for name, row in doc["table"].items()}


@pytest.mark.slow
def test_bc_with_the_shipped_config_matches_the_expert_around_the_obstacle(tmp_path):
    run = tmp_path / "bc"
    assert train.main(["--algo", "bc", "--scenario", "triangle_obstacle", "--run-dir", str(run),
                       "--eval-episodes", "10", "--no-progress"]) == 0
    table = _comparison(run)
    expert, bc = table["mean_tracking_error"]
    assert bc < 1.5 * expert
    assert table["finish_rate"][1] == 1.0 and table["obstacle_collisions"][1] == 0


@pytest.mark.slow
def test_ppo_from_scratch_reaches_the_expert_on_the_triangle(tmp_path):
    """The learning-results issue's bounds, with the budget of results/ (8M robot-steps,
    ~8-10 minutes on one core): tail tracking error within 1.2x of the expert's,
    control effort within 3x, every episode finished."""
    run = tmp_path / "ppo"
    assert train.main(["--algo", "ppo", "--run-dir", str(run), "--eval-episodes", "10",
                       "--timesteps", "8000000", "--no-progress"]) == 0
    table = _comparison(run)
    assert table["finish_rate"][1] == 1.0
    expert, ppo = table["tail_tracking_error"]
    assert ppo <= 1.2 * expert
    expert, ppo = table["control_effort"]
    assert ppo <= 3.0 * expert


@pytest.mark.slow
def test_ppo_robust_holds_on_both_splits_for_a_seed_results_did_not_use(tmp_path):
    """Issue 18's item 2 on the triangle with the shipped ``ppo_robust.yaml`` (40 M
    robot-steps, ~8 minutes on one core) and a training seed the committed rows do not use,
    against the expert on the same 20 episodes of each split: train split tail within 1.2x
    of the expert's, effort within 3x, no contact; test split tail within 1.5x, every
    episode finished (the expert finishes every one), no contact. Measured: see
    results/README.md (the ppo_robust rows, seeds 0-2)."""
    run = tmp_path / "robust"
    config = os.path.join(CONFIG_DIR, "ppo_robust.yaml")
    assert train.main(["--config", config, "--seed", "3",
                       "--run-dir", str(run), "--eval-episodes", "0", "--no-progress"]) == 0
    for split, tail_bound in (("train", 1.2), ("test", 1.5)):
        agg = {spec: evaluate("triangle", spec, episodes=20, seed=2000, split=split)[1]
               ["aggregate"] for spec in ("expert", str(run))}
        expert, model = agg["expert"], agg[str(run)]
        assert model["tail_tracking_error"]["mean"] <= tail_bound * \
            expert["tail_tracking_error"]["mean"], split
        assert model["finish_rate"]["mean"] == 1.0, split  # the expert finishes every one
        assert model["contact_share"]["mean"] == 0.0, split
        if split == "train":
            assert model["control_effort"]["mean"] <= 3.0 * expert["control_effort"]["mean"]
