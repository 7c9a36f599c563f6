"""Behaviour cloning: the action-matching loss falls, the clone tracks far better than a
random policy, `--algo bc` saves a PPO model, PPO can start from it, DAgger adds data."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines import evaluate, train
from baselines.bc import NoisyExpertPolicy, clone_expert, collect
from baselines.rollout import run_episodes
from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy, ModelPolicy, RandomPolicy

SMALL = {"dataset": {"episodes": 6, "seed": 500, "action_noise": 0.1},
         "training": {"epochs": 8, "batch_size": 256}}


def _ppo(config, n_envs=1):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    torch.set_num_threads(1)
    venv = VecNormalize(FormationSB3VecEnv(config, num_envs=n_envs))
    model = PPO("MlpPolicy", venv, device="cpu", seed=0, n_steps=32, batch_size=48,
                policy_kwargs={"net_arch": [64, 64]})
    return model, venv


def _tracking(config, actor, episodes=2):
    return run_episodes(config, actor, episodes, seed=0).aggregate()["mean_tracking_error"]["mean"]


def test_dataset_from_batched_expert_rollouts():
    cfg = scenarios.get("triangle")
    data = collect(cfg, NoisyExpertPolicy(cfg, 0.0), 2, seed=0, gamma=0.99)
    steps = sum(len(run_episodes(cfg, ExpertPolicy(cfg), 1, seed=s).trajectory(0)) - 1
                for s in (0, 1))
    assert len(data) == steps * cfg.m  # one row per robot and step
    assert data.obs.dtype == np.float32 and data.obs.shape[1] == 15
    assert np.abs(data.actions).max() <= 1.0
    # labels are the expert's normalised actions, also under executed-action noise
    noisy = collect(cfg, NoisyExpertPolicy(cfg, 0.3), 1, seed=0, gamma=0.99)
    np.testing.assert_allclose(ExpertPolicy(cfg).predict(noisy.obs)[0], noisy.actions, atol=1e-4)


def test_bc_reduces_the_loss_and_tracks_far_better_than_random():
    cfg = scenarios.get("triangle")
    model, venv = _ppo(cfg)
    out = clone_expert(model, venv, cfg, SMALL, seed=0)
    hist = out["history"]
    assert len(hist) == 8 and out["dataset_rows"] > 5000
    assert hist[-1]["nll"] < hist[0]["nll"] - 0.3
    assert hist[-1]["mse"] < 0.2 * hist[0]["mse"]
    assert hist[-1]["holdout_mse"] < 0.01
    # the VecNormalize statistics come from the dataset
    assert venv.obs_rms.count == out["dataset_rows"]
    bc = _tracking(cfg, ModelPolicy(model, venv))
    random = _tracking(cfg, RandomPolicy())
    expert = _tracking(cfg, ExpertPolicy(cfg))
    assert bc < 0.3 * random
    assert bc < 1.5 * expert


def test_dagger_and_off_policy_actor_cloning():
    cfg = scenarios.get("triangle", max_cycles=200)
    model, venv = _ppo(cfg)
    settings = {**SMALL, "training": {"epochs": 3}, "dagger": {"rounds": 1, "episodes": 2,
                                                              "epochs": 2}}
    out = clone_expert(model, venv, cfg, settings, seed=0)
    assert len(out["history"]) == 5 and out["dagger"][0]["new_rows"] > 0
    assert out["dagger"][0]["rows"] == out["dataset_rows"]

    from stable_baselines3 import TD3

    td3 = TD3("MlpPolicy", venv, device="cpu", seed=0, policy_kwargs={"net_arch": [64, 64]})
    hist = clone_expert(td3, venv, cfg, {**SMALL, "training": {"epochs": 4}}, seed=0)["history"]
    assert hist[-1]["mse"] < 0.5 * hist[0]["mse"]
    actor = td3.policy.actor.state_dict()
    target = td3.policy.actor_target.state_dict()
    assert all(np.array_equal(actor[k].numpy(), target[k].numpy()) for k in actor)


def test_bc_cli_saves_a_ppo_model_that_evaluate_loads(tmp_path):
    run = tmp_path / "bc"
    assert train.main(["--algo", "bc", "-o", "bc.dataset.episodes=4", "-o",
                       "bc.training.epochs=6", "--dagger", "1", "-o", "bc.dagger.episodes=2",
                       "-o", "bc.dagger.epochs=2", "--run-dir", str(run), "--eval-episodes",
                       "2", "--no-progress"]) == 0
    info = json.loads((run / "run.json").read_text())
    assert info["algo"] == "bc" and info["model_algo"] == "ppo" and info["init_from_expert"]
    assert (run / "bc_history.csv").is_file() and info["bc"]["dataset_rows"] > 0
    assert info["bc"]["dagger_rounds"] == 1 and info["bc"]["epochs"] == 8
    from stable_baselines3 import PPO

    PPO.load(run / "model.zip", device="cpu")
    out = tmp_path / "bc.json"
    assert evaluate.main(["--policy", str(run), "--episodes", "2", "--quiet",
                          "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    cmp = json.loads((run / "comparison.json").read_text())
    expert = cmp["table"]["mean_tracking_error"]["expert"]["mean"]
    assert res["policy"]["algo"] == "bc"
    assert res["aggregate"]["mean_tracking_error"]["mean"] < 2.0 * expert
    assert res["aggregate"]["path_progress"]["mean"] == 1.0


def test_ppo_fine_tuning_starts_from_the_clone(tmp_path):
    run = tmp_path / "ppo_bc"
    assert train.main(["--algo", "ppo", "--init-from-expert", "--hp", "n_steps=32",
                       "--hp", "batch_size=48", "--n-envs", "1", "--timesteps", "64",
                       "-o", "bc.dataset.episodes=4", "-o", "bc.training.epochs=6",
                       "--dagger", "0", "--run-dir", str(run), "--eval-episodes", "2",
                       "--no-progress"]) == 0
    info = json.loads((run / "run.json").read_text())
    assert info["init_from_expert"] and info["num_timesteps"] == 96
    cfg = json.loads((run / "comparison.json").read_text())["table"]["mean_tracking_error"]
    labels = list(cfg)
    assert cfg[labels[1]]["mean"] < 2.0 * cfg["expert"]["mean"]
    from stable_baselines3 import PPO

    model = PPO.load(run / "model.zip", device="cpu")
    assert float(model.policy.log_std.detach().mean()) == pytest.approx(-1.0, abs=0.05)  # finetune
