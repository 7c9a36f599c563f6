"""Held-out test conditions: ``split="test"`` in every entry point, what it changes, and
that the expert still solves it."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.config import with_overrides
from formation_envs.sim import make_sim

FIXED = [n for n in scenarios.names() if n != "procedural"]


@pytest.mark.parametrize("name", FIXED)
def test_test_split_changes_start_path_noise_and_drift(name):
    train, test = scenarios.get(name), scenarios.get(name, split="test")
    assert (train.split, test.split) == ("train", "test")
    assert test.path != train.path  # perturbed path parameters
    assert test.init_heading_noise == pytest.approx(math.pi)
    assert test.init_position_noise > train.init_position_noise
    assert test.noise.measurement and test.noise.actuation
    assert math.hypot(*test.disturbance) > 0.0
    # everything else is the scenario's own
    for field in ("formation", "obstacles", "gains", "dt", "max_cycles", "rewards"):
        assert getattr(test, field) == getattr(train, field), field
    # user overrides apply on top of the split
    assert scenarios.get(name, split="test", dt=0.02).noise == test.noise


def test_test_split_headings_cover_the_circle():
    sim = make_sim(scenarios.get("triangle", split="test"), num_envs=400, seed=0)
    phi = sim.pose[..., 2].ravel()
    counts, _ = np.histogram(phi, bins=8, range=(-math.pi, math.pi))
    assert counts.min() > 0.5 * counts.mean()  # roughly uniform over [-pi, pi)
    train = make_sim(scenarios.get("triangle"), num_envs=400, seed=0).pose[..., 2]
    nominal = np.asarray(scenarios.get("triangle").initial_poses)[:, 2]
    assert np.abs(train - nominal).max() <= 0.1 + 1e-12


def test_every_entry_point_accepts_the_split():
    noise = scenarios.get("triangle", split="test").noise
    assert fe.parallel_env("triangle", split="test").config.noise == noise
    assert gym.make(fe.env_id("triangle"), split="test").unwrapped.config.noise == noise
    envs = gym.make_vec(fe.env_id("triangle"), num_envs=2, split="test")
    assert envs.unwrapped.config.split == "test"
    pytest.importorskip("stable_baselines3")
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    assert FormationSB3VecEnv("triangle", num_envs=2, split="test").config.split == "test"


def test_baselines_evaluate_records_the_split(tmp_path):
    from baselines import evaluate

    out = tmp_path / "test.json"
    assert evaluate.main(["--scenario", "triangle", "--policy", "expert", "--episodes", "2",
                          "--split", "test", "--out", str(out), "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert data["split"] == "test"
    assert data["aggregate"]["finish_rate"]["mean"] == 1.0


@pytest.mark.parametrize("bad", ["validation", "", None, 1])
def test_unknown_split_is_refused(bad):
    with pytest.raises(ValueError, match="split"):
        scenarios.get("triangle", split=bad)
    with pytest.raises(ValueError, match="split"):
        fe.parallel_env("triangle", split=bad)


def test_a_built_config_cannot_change_split_silently():
    with pytest.raises(ValueError, match=r"split: .*scenarios\.get\('triangle', split='test'\)"):
        with_overrides(scenarios.get("triangle"), split="test")


@pytest.mark.parametrize("name", FIXED)
def test_expert_finishes_the_test_split_without_collisions(name):
    cfg = scenarios.get(name, split="test")
    sim = make_sim(cfg, num_envs=3, seed=100)
    done = np.zeros(3, dtype=bool)
    finished = np.zeros(3, dtype=bool)
    for _ in range(cfg.max_cycles):
        result = sim.step(ExpertPolicy(sim).controls(sim.observe()))
        assert np.all(result.terms["obstacle_collision"][~done] == 0.0)
        finished |= result.terminated & ~done
        done |= result.terminated | result.truncated
        if done.all():
            break
    assert finished.all()
