"""The SB3 VecEnv's per-index methods against SB3's documented contract.

The oracle is SB3 itself: ``VecEnv``'s docstrings (``get_attr``: "Return attribute from
vectorized environment" per index; ``set_options``: a dict for every env or a list, "passed
to the environment at the next reset") and ``DummyVecEnv``, which implements them by
calling each of its envs. Where a row of the formation VecEnv behaves like one env, the
same calls on a ``DummyVecEnv`` over Gymnasium envs must give the same kind of answer; the
states reached are compared with the single Gymnasium env (a different view).
"""

from __future__ import annotations

import copy
import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from formation_envs import scenarios
from formation_envs.envs.sb3 import FormationSB3VecEnv

ID = "FormationEnvs/Triangle-v1"
M = scenarios.get("triangle").m
B = 3


def _venv(**kw) -> FormationSB3VecEnv:
    venv = FormationSB3VecEnv("triangle", num_envs=B, **kw)
    venv.seed(0)
    venv.reset()
    return venv


def _dummy(n: int = 2) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make(ID) for _ in range(n)])


def _copy_obs(venv, obs, b):
    """Copy ``b``'s rows as the single (joint) env's observation."""
    return obs[b * M:(b + 1) * M].reshape(-1)


def _single_reset(seed=None, rng=None, options=None):
    env = gym.make(ID)
    if rng is not None:
        env.reset(seed=0)
        env.unwrapped.np_random = rng
        return env.reset(options=options)[0]
    return env.reset(seed=seed, options=options)[0]


# -- get_attr / set_attr -------------------------------------------------------------------


def test_get_attr_one_value_per_index_like_dummyvecenv():
    venv, dummy = _venv(), _dummy()
    for indices, n in ((None, B * M), (1, 1), ([0, 4], 2), (np.int64(2), 1), ([-1], 1)):
        got = venv.get_attr("render_mode", indices)
        assert got == [None] * n
        assert len(dummy.get_attr("render_mode", None if indices is None else 0)) == (
            2 if indices is None else 1)
    assert venv.get_attr("observation_space", [0])[0] == venv.observation_space
    assert venv.get_attr("agent", [0, 4, 8]) == ["robot_0", "robot_1", "robot_2"]
    assert venv.get_attr("np_random", [3])[0] is venv.sim.rngs[1]
    assert venv.get_attr("max_cycles", [0]) == [scenarios.get("triangle").max_cycles]
    with pytest.raises(IndexError):
        venv.get_attr("render_mode", [B * M])


def test_vecenv_only_attributes_are_not_row_attributes():
    venv, dummy = _venv(), _dummy()
    with pytest.raises(AttributeError, match="num_envs"):
        venv.get_attr("num_envs")  # the VecEnv's, not a row's (the old code returned it)
    assert venv.has_attr("action_masks") is dummy.has_attr("action_masks") is False
    assert venv.has_attr("config") and venv.has_attr("np_random")


def test_set_attr_acts_on_the_given_rows_only_like_dummyvecenv():
    venv, dummy = _venv(), _dummy()
    dummy.set_attr("tag", "a", indices=[0])
    venv.set_attr("tag", "a", indices=[0])
    assert venv.get_attr("tag", [0]) == dummy.get_attr("tag", [0]) == ["a"]
    with pytest.raises(AttributeError):
        dummy.get_attr("tag", [1])
    with pytest.raises(AttributeError):
        venv.get_attr("tag", [1])


def test_set_attr_np_random_seeds_the_copy_of_those_rows():
    venv = _venv()
    other = venv.get_attr("np_random", [0])[0]
    venv.set_attr("np_random", np.random.default_rng(42), indices=[4])  # copy 1
    assert venv.get_attr("np_random", [0])[0] is other
    expected = _single_reset(rng=np.random.default_rng(42))
    (obs4, info), = venv.env_method("reset", indices=[4])
    assert info == {}
    np.testing.assert_array_equal(_copy_obs(venv, venv._observations(), 1), expected)
    np.testing.assert_array_equal(obs4, expected.reshape(M, -1)[1])
    with pytest.raises(ValueError, match="np_random"):
        venv.set_attr("np_random", 3, indices=[0])


def test_set_attr_of_shared_or_fixed_attributes_raises():
    venv = _venv()
    with pytest.raises(ValueError, match="max_cycles.*every row"):
        venv.set_attr("max_cycles", 4, indices=[0])
    with pytest.raises(AttributeError, match="render_mode"):
        venv.set_attr("render_mode", "rgb_array")
    with pytest.raises(AttributeError, match="config"):
        venv.set_attr("config", None, indices=[0])
    venv.set_attr("max_cycles", 4)
    ends = [venv.step(np.zeros((B * M, 2)))[2].all() for _ in range(4)]
    assert ends == [False, False, False, True]


# -- env_method ----------------------------------------------------------------------------


def test_env_method_reset_resets_each_copy_once(monkeypatch):
    venv = _venv()
    for _ in range(3):
        venv.step(np.full((B * M, 2), 0.5))
    before = venv.sim.pose.copy()
    calls = []
    real = venv.sim.reset
    monkeypatch.setattr(venv.sim, "reset", lambda *a, **k: (calls.append(k), real(*a, **k)))
    out = venv.env_method("reset", seed=7, indices=[0, 1, 2, 5])  # copy 0 thrice, copy 1 once
    assert len(calls) == 1
    np.testing.assert_array_equal(calls[0]["mask"], [True, True, False])
    assert len(out) == 4 and all(isinstance(o, tuple) and o[1] == {} for o in out)
    np.testing.assert_array_equal(venv.sim.pose[2], before[2])  # untouched copy
    assert venv.sim.steps.tolist() == [0, 0, 3]
    obs = venv._observations()
    np.testing.assert_array_equal(_copy_obs(venv, obs, 0), _single_reset(seed=7))
    np.testing.assert_array_equal(_copy_obs(venv, obs, 1), _single_reset(seed=7))
    np.testing.assert_array_equal(out[3][0], obs[5])


def test_env_method_of_what_rows_cannot_do_raises():
    venv = _venv()
    with pytest.raises(ValueError, match="step"):
        venv.env_method("step", np.zeros(2), indices=[0])
    with pytest.raises(AttributeError, match="seed"):
        venv.env_method("seed", 3, indices=[0])
    with pytest.raises(AttributeError, match="compute_reward"):
        venv.env_method("compute_reward", indices=[0])
    with pytest.raises(ValueError, match="close"):
        venv.env_method("close", indices=[0])
    with pytest.raises(ValueError, match="initial_poses"):
        venv.env_method("reset", options={"initial_poses": np.zeros((M, 3))}, indices=[0])
    with pytest.raises(ValueError, match="allowed"):
        venv.env_method("reset", options={"bad": 1}, indices=[0])
    venv.set_attr("hello", lambda x: x + 1, indices=[1])
    assert venv.env_method("hello", 1, indices=[1]) == [2]


def test_env_is_wrapped_per_index_like_dummyvecenv():
    venv, dummy = _venv(), _dummy()
    assert dummy.env_is_wrapped(Monitor) == [False, False]
    assert venv.env_is_wrapped(Monitor) == [False] * (B * M)
    assert venv.env_is_wrapped(Monitor, indices=[2, 3]) == [False, False]
    VecMonitor(venv)  # checks env_is_wrapped(Monitor)[0]


# -- images ---------------------------------------------------------------------------------


def test_get_images_without_rgb_array_warns_like_dummyvecenv():
    venv, dummy = _venv(), _dummy()
    with pytest.warns(UserWarning):
        want = dummy.get_images()
    with pytest.warns(UserWarning):
        got = venv.get_images()
    assert want == [None] * 2 and got == [None] * (B * M)


def test_get_images_one_per_row():
    venv = _venv(render_mode="rgb_array")
    for _ in range(3):
        venv.step(np.full((B * M, 2), 0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        images = venv.get_images()
    assert len(images) == B * M
    for b in range(B):
        for i in range(M):
            assert images[b * M + i] is images[b * M]
    assert images[0].dtype == np.uint8 and images[0].ndim == 3
    assert not np.array_equal(images[0], images[M])  # copies started apart (seeds 0 and 3)
    assert venv.env_method("render", indices=[M])[0].shape == images[0].shape
    big = venv.render()
    h, w, _ = images[0].shape
    assert big.shape[0] % h == 0 and big.shape[1] % w == 0
    assert big.shape[0] * big.shape[1] >= B * h * w  # one tile per copy


def test_human_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode"):
        FormationSB3VecEnv("triangle", render_mode="human")


# -- set_options ----------------------------------------------------------------------------


def _poses(shift: float) -> np.ndarray:
    return np.asarray(scenarios.get("triangle").initial_poses, dtype=np.float64) + shift


def test_set_options_dict_reaches_every_copy_like_dummyvecenv():
    opts = {"initial_poses": _poses(0.25)}
    dummy = DummyVecEnv([lambda: gym.make(ID) for _ in range(B)])
    dummy.seed(0)
    dummy.set_options(opts)
    want = dummy.reset()
    venv = FormationSB3VecEnv("triangle", num_envs=B)
    venv.seed(0)
    venv.set_options(opts)
    got = venv.reset()
    np.testing.assert_array_equal(got.reshape(B, -1), want)
    # options are used once, as SB3 documents ("at the next reset")
    np.testing.assert_allclose(venv.sim.pose, np.broadcast_to(_poses(0.25), venv.sim.pose.shape))
    venv.reset()
    assert not np.allclose(venv.sim.pose[0], _poses(0.25))


def test_set_options_list_per_row():
    venv = FormationSB3VecEnv("triangle", num_envs=B)
    opts = [{} for _ in range(B * M)]
    for i in range(M):
        opts[M + i] = {"initial_poses": _poses(0.5)}  # every row of copy 1
    venv.set_options(opts)
    venv.reset()
    np.testing.assert_allclose(venv.sim.pose[1], _poses(0.5))
    assert not np.allclose(venv.sim.pose[0], _poses(0.5))
    opts[M] = {}  # copy 1's rows disagree
    venv.set_options(opts)
    with pytest.raises(ValueError, match="copy 1"):
        venv.reset()
    with pytest.raises(ValueError, match="one dict per row"):
        venv.set_options([{}])
    venv.set_options({"unknown": 1})
    with pytest.raises(ValueError, match="allowed: initial_poses"):
        venv.reset()


def test_set_options_are_kept_by_sb3_wrappers():
    venv = VecMonitor(FormationSB3VecEnv("triangle", num_envs=1))
    venv.set_options({"initial_poses": _poses(0.1)})
    venv.reset()
    np.testing.assert_allclose(venv.unwrapped.sim.pose[0], _poses(0.1))
    assert copy.deepcopy(venv.unwrapped._options) == [{}] * M
