"""The run layer both frameworks share (baselines.runs, baselines.training_config): one
validated config for SB3 and RLlib whose errors name the field and the allowed range, the
run directory and run.json, checkpoint names, resume detection, the learning curve, and
atomic folders; the committed runs under results/ stay readable."""

from __future__ import annotations

import argparse
import glob
import json
import os

import numpy as np
import pytest

pytest.importorskip("yaml")

from baselines import runs
from baselines import training_config as tc

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _raw(framework: str, **changes):
    return {"version": 1, "framework": framework,
            **({"algo": "ppo"} if framework == "sb3" else {}), **changes}


@pytest.mark.parametrize("framework", ["sb3", "rllib"])
@pytest.mark.parametrize(("change", "message"), [
    ({"seed": -1}, "seed: expected an integer >= 0, got -1"),
    ({"timesteps": 1.5}, "timesteps: expected an integer >= 0, got 1.5"),
    ({"torch_threads": 0}, "torch_threads: expected an integer >= 1, got 0"),
    ({"checkpoint": {"keep": 0}}, "checkpoint.keep: expected an integer >= 1, got 0"),
    ({"log": {"every": "often"}}, "log.every: expected an integer >= 1, got 'often'"),
    ({"eval": {"episodes": -2}}, "eval.episodes: expected an integer >= 0, got -2"),
    ({"eval": {"sed": 1}}, r"eval.sed: unknown key \(allowed: episodes, seed\)"),
    ({"scenario": 3}, "scenario: expected a name, got 3"),
    ({"hyperparams": [1]}, "hyperparams: expected a mapping"),
    ({"version": 2}, "version: cfg.yaml has version 2"),
    ({"bogus": 1}, r"bogus: unknown config key in cfg.yaml \(framework "),
])
def test_one_validator_for_both_frameworks(framework, change, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        tc.validate(_raw(framework, **change), "cfg.yaml")


@pytest.mark.parametrize(("change", "message"), [
    ({"n_envs": 0}, "n_envs: expected an integer >= 1, got 0"),
    ({"vecnormalize": {"clip_obs": 0}}, "vecnormalize.clip_obs: expected a finite number > 0"),
    ({"vecnormalize": {"epsilon": -1.0}}, "vecnormalize.epsilon: expected a finite number > 0"),
    ({"vecnormalize": {"norm_obs": "yes"}}, "vecnormalize.norm_obs: expected True or False"),
    ({"checkpoint": {"replay_buffer": 1}}, "checkpoint.replay_buffer: expected True or False"),
    ({"algo": "dqn"}, "algo: unknown algorithm 'dqn'"),
    ({"algo": None}, "algo: missing in cfg.yaml"),
    ({"policies": "shared"}, "policies: unknown config key"),
])
def test_sb3_fields(change, message):
    with pytest.raises(ValueError, match=f"^{message}"):
        tc.validate(_raw("sb3", **change), "cfg.yaml")


def test_framework_of_a_config():
    cfg = tc.validate({"version": 1, "algo": "ppo"})  # no framework key: SB3
    assert cfg["framework"] == "sb3" and cfg["n_envs"] == 8
    assert tc.validate({"version": 1}, framework="rllib")["algo"] == "ppo"
    with pytest.raises(ValueError, match="^framework: c is for 'rllib', expected 'sb3'"):
        tc.validate(_raw("rllib"), "c", "sb3")
    with pytest.raises(ValueError, match="^framework: expected one of sb3, rllib, got 'tf'"):
        tc.validate({"version": 1, "framework": "tf"})
    for name in ("ppo", "sac", "bc"):
        assert tc.load_config(tc.config_path(name))["framework"] == "sb3"
    assert tc.load_config(tc.config_path("ppo", "rllib"))["framework"] == "rllib"


def _args(**given):
    fields = dict(algo=None, config=None, scenario=None, env=[], hp=[], override=[],
                  timesteps=None, seed=None, n_envs=None, eval_episodes=None, run_dir=None,
                  resume=False, init_from_expert=False, dagger=None, max_minutes=None,
                  num_env_runners=None)
    fields.update(given)
    return argparse.Namespace(**fields)


def test_fresh_and_resumed_configs(tmp_path):
    cfg = tc.fresh_config(_args(algo="ppo", seed=4, hp=["n_steps=32"], env=["max_cycles=20"],
                                max_minutes=1.0), "sb3")
    assert cfg["seed"] == 4 and cfg["hyperparams"]["n_steps"] == 32
    assert cfg["env"] == {**cfg["env"], "max_cycles": 20}
    assert cfg["timesteps"] == tc.WALL_TIME_ONLY  # --max-minutes alone bounds the run
    # ... except where a schedule decays over the config's timesteps
    robust = tc.fresh_config(_args(config=os.path.join(tc.CONFIG_DIR, "ppo_robust.yaml"),
                                   max_minutes=15.0), "sb3")
    assert robust["timesteps"] == 40_000_000
    assert robust["hyperparams"]["learning_rate"] == "linear:3.0e-4"
    annealed = tc.fresh_config(_args(algo="ppo", hp=["learning_rate=linear:1.0e-3"],
                                     max_minutes=1.0), "sb3")
    assert annealed["timesteps"] == tc.read_yaml(tc.config_path("ppo"))["timesteps"]
    assert tc.default_run_dir(cfg) == os.path.join("runs", "ppo_triangle_s4")
    rl = tc.fresh_config(_args(num_env_runners=0, override=["policies=per_robot"]), "rllib")
    assert rl["num_env_runners"] == 0 and rl["algo"] == "ppo"
    assert tc.default_run_dir(rl) == os.path.join("runs", "rllib_ppo_per_robot_triangle_s0")
    # resume: the run's config.yaml and run.json
    run = runs.Run(str(tmp_path / "run"))
    run.create(tc.dump(cfg))
    run.write_info(run.start_info(cfg, "triangle", {}, timesteps=500))
    again, info = tc.resume_config(_args(run_dir=run.path, resume=True, eval_episodes=0))
    assert again["timesteps"] == 500 and again["eval"]["episodes"] == 0
    assert info["status"] == "running" and info["schema_version"] == runs.RUN_SCHEMA_VERSION
    with pytest.raises(ValueError, match="^--resume: --seed cannot be changed"):
        tc.resume_config(_args(run_dir=run.path, resume=True, seed=1))
    with pytest.raises(ValueError, match="^run-dir: .* has no run.json"):
        tc.resume_config(_args(run_dir=str(tmp_path), resume=True))
    with pytest.raises(ValueError, match="already holds a run; pass --resume"):
        run.create("x")


def test_checkpoint_names_and_listing(tmp_path):
    folder = str(tmp_path)
    for t in (300, 20, 4000):
        open(runs.checkpoint_path(folder, t, ".zip"), "w").close()
        os.makedirs(runs.checkpoint_path(folder, t))
    open(os.path.join(folder, ".ckpt_000000000005.zip.tmp"), "w").close()  # a temporary file
    assert os.path.basename(runs.checkpoint_path(folder, 20, ".zip")) == "ckpt_000000000020.zip"
    assert [t for t, _ in runs.list_checkpoints(folder, ".zip", os.path.isfile)] == [20, 300, 4000]
    assert [t for t, _ in runs.list_checkpoints(folder, "", os.path.isdir)] == [20, 300, 4000]
    assert runs.list_checkpoints(str(tmp_path / "none")) == []
    assert runs.next_due(0, 32) == 32 and runs.next_due(64, 32) == 96


def test_atomic_dir_replaces_or_keeps(tmp_path):
    target = tmp_path / "ckpt"
    with runs.atomic_dir(str(target)) as tmp:
        open(os.path.join(tmp, "a"), "w").close()
    assert sorted(os.listdir(target)) == ["a"]
    with pytest.raises(KeyboardInterrupt), runs.atomic_dir(str(target)) as tmp:
        open(os.path.join(tmp, "b"), "w").close()
        raise KeyboardInterrupt  # killed mid-write: the old folder stays, no temporary left
    assert sorted(os.listdir(target)) == ["a"] and os.listdir(tmp_path) == ["ckpt"]
    with runs.atomic_dir(str(target)) as tmp:
        open(os.path.join(tmp, "c"), "w").close()
    assert sorted(os.listdir(target)) == ["c"] and os.listdir(tmp_path) == ["ckpt"]


def test_learning_curve_continues_and_truncates(tmp_path):
    path = str(tmp_path / "learning_curve.csv")
    curve = runs.LearningCurve(path, every=10)
    assert not curve.due(9) and curve.due(10)
    curve.add(12, 4, 1.5, 0.5, 20.0, wall=1.0)
    curve.add(25, 9, 2.5, float("nan"), 20.0, wall=2.0)
    assert curve.next == 30
    later = runs.LearningCurve(path, every=10, timesteps=25, wall_offset=100.0)
    assert later.episodes == 9 and later.next == 30
    later.add(31, 11, 3.0, 0.1, 19.0, wall=0.5)
    data = runs.read_curve(path)
    assert list(data["timesteps"]) == [12, 25, 31]
    assert list(data["wall_time_s"]) == [1.0, 2.0, 100.5] and np.isnan(data["ep_return_std"][1])
    runs.truncate_curve(path, 25)
    assert list(runs.read_curve(path)["timesteps"]) == [12, 25]
    with open(path, encoding="utf-8") as fh:
        assert fh.readline().strip() == ",".join(runs.CURVE_COLUMNS)


def _committed_run_dirs() -> list[str]:
    """The run folders under results/ (each holds a run.json)."""
    return [os.path.dirname(p)
            for p in glob.glob(os.path.join(ROOT, "results", "*", "*", runs.RUN_FILE))]


def test_committed_runs_stay_readable():
    found = _committed_run_dirs()
    if not found:
        pytest.skip("no committed runs")
    for run_dir in found:
        path = os.path.join(run_dir, runs.RUN_FILE)
        info = runs.read_run_file(run_dir)
        framework = runs.framework_of_run(info)
        cfg = tc.load_config(os.path.join(run_dir, runs.CONFIG_COPY), framework)
        assert cfg["algo"] == info["algo"] and info["scenario"]
        curve = os.path.join(run_dir, runs.CURVE_FILE)
        if os.path.isfile(curve):
            assert runs.read_curve(curve)["timesteps"].size
        with open(path, encoding="utf-8") as fh:
            json.load(fh)


def test_committed_rllib_runs_keep_their_observation_filter():
    """A committed RLlib run trained behind ``obs_filter`` has the filter's statistics beside
    its modules, so a clone evaluates the policy it trained. Checked on the files a clone
    has: ``*.npz`` is ignored by git except where ``.gitignore`` says otherwise, and the
    RLlib row's file once went missing that way, its policy then run on unnormalised
    observations (tail error 1.03x the expert's where it had read 0.15x)."""
    rllib_runs = [d for d in _committed_run_dirs()
                  if runs.framework_of_run(runs.read_run_file(d)) == "rllib"]
    if not rllib_runs:
        pytest.skip("no committed RLlib runs")
    for run_dir in rllib_runs:
        cfg = tc.load_config(os.path.join(run_dir, runs.CONFIG_COPY), "rllib")
        if cfg.get("obs_filter"):
            assert os.path.isfile(os.path.join(run_dir, runs.RLLIB_MODEL_DIR,
                                               runs.RLLIB_FILTER_FILE)), run_dir
