"""VecNormalize statistics as ``.npz`` + JSON (baselines.vecnormalize): the round trip
restores SB3's ``VecNormalize`` bit for bit (against SB3's own object and its own pickle
round trip), loading never unpickles, pickles of earlier versions are refused with the
conversion command, and the committed runs under ``results/`` carry the new files."""

from __future__ import annotations

import glob
import json
import os
import pickle

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from baselines import evaluate
from baselines.vecnormalize import (
    VECNORMALIZE_FORMAT,
    convert_pickle,
    find_statistics,
    load_vecnormalize,
    read_statistics,
    save_vecnormalize,
)
from formation_envs.envs.sb3 import FormationSB3VecEnv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RMS = {"obs_rms": ("mean", "var", "count"), "ret_rms": ("mean", "var", "count")}


def _env(num_envs: int = 1):
    return FormationSB3VecEnv("triangle", num_envs=num_envs, seed=3)


def _stepped(norm_reward: bool = True) -> VecNormalize:
    """A VecNormalize whose statistics moved away from their initial values, with
    non-default settings."""
    vn = VecNormalize(VecMonitor(_env(2)), norm_reward=norm_reward, clip_obs=7.5,
                      clip_reward=3.25, gamma=0.97, epsilon=1e-7)
    vn.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        vn.step(rng.uniform(-1, 1, (vn.num_envs, 2)).astype(np.float32))
    assert vn.obs_rms.count > 40 and np.any(vn.obs_rms.var != 1.0)
    return vn


def _assert_same(a: VecNormalize, b: VecNormalize) -> None:
    for rms, attrs in RMS.items():
        for attr in attrs:
            x, y = getattr(getattr(a, rms), attr), getattr(getattr(b, rms), attr)
            x, y = np.asarray(x), np.asarray(y)
            assert x.dtype == y.dtype == np.float64 and x.shape == y.shape, (rms, attr)
            assert x.tobytes() == y.tobytes(), (rms, attr)  # bit for bit
    for key in ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward"):
        assert getattr(a, key) == getattr(b, key), key


def test_round_trip_restores_the_statistics_bit_for_bit(tmp_path):
    vn = _stepped()
    path = str(tmp_path / "vecnormalize.npz")
    save_vecnormalize(vn, path)
    loaded = load_vecnormalize(path, _env(), training=False)
    _assert_same(loaded, vn)
    assert loaded.training is False
    # SB3's own save/load (a pickle) gives the same object as ours
    vn.save(str(tmp_path / "sb3.pkl"))
    _assert_same(loaded, VecNormalize.load(str(tmp_path / "sb3.pkl"), _env()))
    # and the same normalisation, bit for bit
    obs = np.random.default_rng(1).normal(0, 3, (5, *vn.observation_space.shape)).astype(
        np.float32)
    assert loaded.normalize_obs(obs).tobytes() == vn.normalize_obs(obs).tobytes()
    reward = np.array([5.0, -40.0, 0.3], dtype=np.float32)
    assert loaded.normalize_reward(reward).tobytes() == vn.normalize_reward(reward).tobytes()
    # resumed training keeps updating them
    assert load_vecnormalize(path, _env(), training=True).training is True


def test_the_file_holds_plain_arrays_and_json(tmp_path):
    vn = _stepped(norm_reward=False)
    path = str(tmp_path / "v.npz")
    save_vecnormalize(vn, path)
    with np.load(path, allow_pickle=False) as data:  # no object arrays in the file
        assert str(data["format"]) == VECNORMALIZE_FORMAT
        assert data["obs_mean"].shape == vn.observation_space.shape
        assert data["ret_var"].shape == () and float(data["gamma"]) == 0.97
        assert json.loads(str(data["settings"])) == {"norm_obs": True, "norm_reward": False}
    stats = read_statistics(path)
    assert stats["norm_reward"] is False and float(stats["clip_reward"]) == 3.25


def test_loading_never_unpickles(tmp_path, monkeypatch):
    path = str(tmp_path / "v.npz")
    save_vecnormalize(_stepped(), path)
    calls = []
    real_load = np.load

    def spy_load(*args, **kwargs):
        calls.append(kwargs.get("allow_pickle"))
        return real_load(*args, **kwargs)

    def no_pickle(*args, **kwargs):
        raise AssertionError("the loader unpickled something")

    monkeypatch.setattr(np, "load", spy_load)
    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, no_pickle)
    load_vecnormalize(path, _env())
    assert calls == [False]  # np.load(..., allow_pickle=False), once


def test_an_object_array_is_refused_without_running_it(tmp_path, capsys):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path = str(tmp_path / "v.npz")
    arrays = {k: np.array(1.0) for k in ("obs_count", "ret_mean", "ret_var", "ret_count",
                                         "clip_obs", "clip_reward", "epsilon", "gamma")}
    np.savez(path, format=np.array(VECNORMALIZE_FORMAT), obs_mean=np.zeros(15),
             obs_var=np.ones(15), settings=np.array([Payload()], dtype=object), **arrays)
    with pytest.raises(ValueError, match="corrupt or truncated"):
        load_vecnormalize(path, _env())
    assert not marker.exists()


@pytest.mark.parametrize(("change", "message"), [
    ({"obs_mean": np.zeros(4)}, "obs_var has shape"),
    ({"gamma": np.zeros(2)}, "gamma has shape"),
    ({"obs_count": np.array(3, dtype=np.int64)}, "obs_count is int64"),
    ({"settings": np.array("{}")}, "settings must give norm_obs and norm_reward"),
])
def test_malformed_statistics_name_the_entry(tmp_path, change, message):
    path = str(tmp_path / "v.npz")
    save_vecnormalize(_stepped(), path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(change)
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=message):
        read_statistics(path)


def test_statistics_of_another_observation_size_are_refused(tmp_path):
    path = str(tmp_path / "v.npz")
    save_vecnormalize(_stepped(), path)
    with pytest.raises(ValueError, match=r"for observations of shape \(15,\), the env gives"):
        load_vecnormalize(path, FormationSB3VecEnv("triangle_obstacle"))


def test_a_pickle_of_an_earlier_version_is_refused_then_converted(tmp_path, capsys):
    vn = _stepped()
    run = tmp_path / "run"
    run.mkdir()
    vn.save(str(run / "vecnormalize.pkl"))  # what earlier versions wrote beside model.zip
    (run / "model.zip").write_bytes(b"")
    with pytest.raises(ValueError, match="python -m baselines.vecnormalize .*vecnormalize.pkl"):
        find_statistics(str(run / "model.zip"))
    out = convert_pickle(str(run / "vecnormalize.pkl"))
    assert out == str(run / "vecnormalize.npz")
    assert find_statistics(str(run / "model.zip")) == out
    _assert_same(load_vecnormalize(out, _env()), vn)


def test_evaluate_refuses_a_run_with_only_the_old_pickle(tmp_path, capsys):
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    run.mkdir()
    vn = _stepped()
    PPO("MlpPolicy", vn, n_steps=8, batch_size=8, device="cpu").save(str(run / "model.zip"))
    vn.save(str(run / "vecnormalize.pkl"))
    assert evaluate.main(["--policy", str(run / "model.zip"), "--algo", "ppo",
                          "--episodes", "1", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "python -m baselines.vecnormalize" in err[0]


def test_committed_runs_have_npz_statistics_and_no_pickle():
    models = glob.glob(os.path.join(ROOT, "results", "**", "model.zip"), recursive=True)
    if not models:
        pytest.skip("no committed runs")
    assert not glob.glob(os.path.join(ROOT, "results", "**", "*vecnormalize*.pkl"),
                         recursive=True)
    for model in models:
        stats = read_statistics(find_statistics(model))
        assert stats["obs_mean"].ndim == 1 and float(stats["obs_count"]) > 1
