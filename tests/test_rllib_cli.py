"""RLlib's bad input on the command line, checked without Ray: an unknown framework, a missing
ray (the install hint), a bad runner count, SB3-only options, bad RLlib configs and RLlib run
folders that cannot be evaluated. Each is one ``error:`` line and exit code 2."""

from __future__ import annotations

import json
import os
import sys

import pytest

pytest.importorskip("yaml")

from baselines import evaluate, train
from baselines import rllib_train as rt
from baselines import training_config as tc
from baselines.policies import INSTALL_HINT, find_rllib_model


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.fixture
def no_ray(monkeypatch):
    """``import ray`` fails, as in a venv without the rllib extra (None in sys.modules makes
    the import raise ImportError)."""
    monkeypatch.setitem(sys.modules, "ray", None)
    monkeypatch.setitem(sys.modules, "ray.rllib", None)


def _fake_rllib_run(path) -> None:
    """A run folder as rllib_train writes it: run.json (framework rllib) and model/ with the
    metadata RLlib writes for a module checkpoint, but no usable module."""
    os.makedirs(path / "model")
    (path / "run.json").write_text(json.dumps({"framework": "rllib", "algo": "ppo",
                                               "scenario": "triangle"}))
    (path / "model" / "metadata.json").write_text(json.dumps({"state_file": "module_state"}))


def test_unknown_framework_is_one_line(capsys):
    assert train.main(["--framework", "tensorflow", "--algo", "ppo"]) == 2
    err = _error(capsys)
    assert "--framework" in err and "'sb3', 'rllib'" in err


def test_missing_ray_names_the_extra(no_ray, tmp_path, capsys):
    assert train.main(["--framework", "rllib", "--run-dir", str(tmp_path / "run")]) == 2
    assert INSTALL_HINT in _error(capsys)
    assert not (tmp_path / "run").exists()  # refused before anything is written
    # an RLlib run folder cannot be evaluated without ray either, and says why
    _fake_rllib_run(tmp_path / "r")
    assert evaluate.main(["--policy", str(tmp_path / "r"), "--episodes", "1"]) == 2
    assert INSTALL_HINT in _error(capsys)


def test_missing_ray_on_resume_of_an_rllib_run(no_ray, tmp_path, capsys):
    _fake_rllib_run(tmp_path / "r")
    assert train.main(["--run-dir", str(tmp_path / "r"), "--resume"]) == 2
    assert INSTALL_HINT in _error(capsys)


@pytest.mark.parametrize(("value", "expected"), [("-1", "expected an integer >= 0, got -1"),
                                                 ("two", "expected an integer >= 0, got 'two'")])
def test_bad_runner_count(value, expected, capsys):
    assert train.main(["--framework", "rllib", "--num-env-runners", value]) == 2
    err = _error(capsys)
    assert "--num-env-runners" in err and expected in err


def test_runner_count_needs_rllib(capsys):
    assert train.main(["--algo", "ppo", "--num-env-runners", "2"]) == 2
    assert "--num-env-runners: only with --framework rllib" in _error(capsys)


@pytest.mark.parametrize("flag", [["--n-envs", "4"], ["--init-from-expert"], ["--dagger", "1"]])
def test_sb3_only_options_are_refused(flag, capsys):
    assert train.main(["--framework", "rllib", *flag]) == 2
    assert "not available with --framework rllib" in _error(capsys)


def test_resume_refuses_another_framework(tmp_path, capsys):
    _fake_rllib_run(tmp_path / "r")
    assert train.main(["--run-dir", str(tmp_path / "r"), "--resume", "--framework", "sb3"]) == 2
    assert "was trained with 'rllib', not 'sb3'" in _error(capsys)


def test_shipped_rllib_config_is_valid():
    cfg = rt.load_config(rt.config_path("ppo"))
    assert cfg["framework"] == "rllib" and cfg["algo"] == "ppo" and cfg["version"] == 1
    assert cfg["policies"] in tc.POLICY_MODES
    assert tc.framework_of_file(rt.config_path("ppo")) == "rllib"
    assert cfg == tc.load_config(tc.config_path("ppo", "rllib"))  # one config module


@pytest.mark.parametrize(("override", "field"), [
    ({"policies": "each"}, "policies: expected one of shared, per_robot"),
    ({"num_env_runners": -1}, "num_env_runners: expected an integer >= 0"),
    ({"num_env_runners": 1.5}, "num_env_runners: expected an integer >= 0"),
    ({"reward_scale": 0}, "reward_scale: expected a finite number > 0"),
    ({"reward_scale": float("inf")}, "reward_scale: expected a finite number > 0"),
    ({"framework": "sb3"}, "framework:"),
    ({"algo": "sac"}, "algo: framework rllib trains ppo"),
    ({"n_envs": 4}, r"n_envs: unknown config key in cfg.yaml \(framework rllib"),
    ({"checkpoint": {"every": 0}}, "checkpoint.every: expected an integer >= 1"),
    ({"checkpoint": {"replay_buffer": True}}, "checkpoint.replay_buffer: unknown key"),
])
def test_bad_rllib_config_names_the_field(override, field):
    raw = {"version": 1, "framework": "rllib", **override}
    with pytest.raises(ValueError, match=f"^{field}"):
        tc.validate(raw, "cfg.yaml", "rllib")


def test_rllib_run_without_model_is_refused(tmp_path, capsys):
    _fake_rllib_run(tmp_path / "r")
    os.unlink(tmp_path / "r" / "model" / "metadata.json")
    with pytest.raises(ValueError, match="has no model/"):
        find_rllib_model(str(tmp_path / "r"))
    assert evaluate.main(["--policy", str(tmp_path / "r"), "--episodes", "1"]) == 2
    assert "training not finished?" in _error(capsys)


def test_sb3_folders_are_not_taken_for_rllib(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"algo": "ppo"}))
    assert find_rllib_model(str(tmp_path)) is None
    assert find_rllib_model(str(tmp_path / "missing")) is None
