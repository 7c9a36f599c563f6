"""The actor layer: one action mapping, one protocol, and the policies behind it."""

from __future__ import annotations

import numpy as np
import pytest

import formation_envs as fe
from formation_envs import scenarios
from formation_envs.actions import to_actions
from formation_envs.actors import (
    RANDOM_SEED_OFFSET,
    Actor,
    ExpertPolicy,
    ModelPolicy,
    RandomPolicy,
    ZeroPolicy,
    actor_controls,
    to_controls,
)
from formation_envs.sim import make_sim

CFG = scenarios.get("triangle")  # v_max = 2 m/s, omega_max = 4 rad/s


def test_action_mapping_is_linear_onto_the_limits_and_clips():
    a = np.array([[1.0, -1.0], [0.5, 0.25], [3.0, -7.0], [-0.0, 0.0]])
    u = to_controls(a, CFG)
    np.testing.assert_array_equal(u, [[2.0, -4.0], [1.0, 1.0], [2.0, -4.0], [0.0, 0.0]])
    inside = a[:2]
    np.testing.assert_array_equal(to_actions(to_controls(inside, CFG), CFG), inside)
    np.testing.assert_array_equal(to_actions([[10.0, -10.0]], CFG), [[1.0, -1.0]])
    # non-finite entries pass through unchanged (the simulator refuses or zeroes them)
    bad = to_controls(np.array([[np.nan, 0.5], [np.inf, -np.inf], [0.5, 2.0]]), CFG)
    np.testing.assert_array_equal(bad, [[np.nan, 2.0], [np.inf, -np.inf], [1.0, 4.0]])
    assert to_controls(np.zeros((4, 5, 3, 2), dtype=np.float32), CFG).shape == (4, 5, 3, 2)


def test_action_mapping_refuses_what_it_cannot_map():
    with pytest.raises(ValueError, match="v_max / omega_max"):
        to_controls(np.zeros(2), scenarios.get("triangle", v_max=np.inf))
    with pytest.raises(ValueError, match="last axis of 2"):
        to_controls(np.zeros(3), CFG)
    with pytest.raises(ValueError, match="numeric"):
        to_controls("fast", CFG)


def test_every_policy_meets_the_protocol():
    for policy in (ExpertPolicy(CFG), RandomPolicy(seed=0), ZeroPolicy(),
                   ModelPolicy(ZeroPolicy())):
        assert isinstance(policy, Actor)


def test_actor_controls_uses_the_expert_physical_controls_and_maps_the_others():
    sim = make_sim(CFG, num_envs=3, seed=0)
    obs = sim.observe()
    expert = ExpertPolicy(CFG)
    np.testing.assert_array_equal(actor_controls(expert, obs, CFG), expert.controls(obs))
    # the expert's normalised actions are its controls over the limits
    np.testing.assert_allclose(expert.predict(obs)[0] * CFG.action_scale,
                               np.clip(expert.controls(obs), -CFG.action_scale,
                                       CFG.action_scale), rtol=1e-6)
    np.testing.assert_array_equal(actor_controls(ZeroPolicy(), obs, CFG), 0.0)
    # unlimited controls: the expert still runs, exactly, in physical units
    unlimited = scenarios.get("triangle", v_max=np.inf, omega_max=np.inf)
    sim = make_sim(unlimited, num_envs=1, seed=0)
    u = actor_controls(ExpertPolicy(unlimited), sim.observe(), unlimited)
    assert np.isfinite(u).all()


def test_random_policy_draws_each_episode_from_its_own_generator():
    seeds = [4, 9, 11]
    policy = RandomPolicy()
    policy.reset(seeds)
    obs = np.zeros((3, 3, 15))
    first, second = policy.predict(obs)[0], policy.predict(obs)[0]
    for i, s in enumerate(seeds):
        g = np.random.default_rng(s + RANDOM_SEED_OFFSET)  # the documented stream
        np.testing.assert_array_equal(first[i], g.uniform(-1, 1, (3, 2)).astype(np.float32))
        np.testing.assert_array_equal(second[i], g.uniform(-1, 1, (3, 2)).astype(np.float32))
    # an episode's actions do not depend on the episodes beside it
    alone = RandomPolicy()
    alone.reset([9])
    np.testing.assert_array_equal(alone.predict(obs[:1])[0][0], first[1])
    assert np.all(np.abs(first) <= 1.0)


def test_model_policy_normalises_and_reshapes_rows():
    class Recorder:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.seen, self.deterministic = obs, deterministic
            return np.tile([0.5, -0.5], (obs.shape[0], 1)), state

    class Stats:
        def normalize_obs(self, obs):
            return obs * 2.0

    model = Recorder()
    policy = ModelPolicy(model, vecnormalize=Stats(), deterministic=False)
    obs = np.arange(2 * 3 * 4, dtype=np.float64).reshape(2, 3, 4)
    action, _ = policy.predict(obs)
    assert action.shape == (2, 3, 2) and model.seen.shape == (6, 4)
    assert model.seen.dtype == np.float32 and model.deterministic is False
    np.testing.assert_array_equal(model.seen, 2.0 * obs.reshape(6, 4))


def test_expert_policy_is_exported_at_the_top_level():
    assert fe.ExpertPolicy is ExpertPolicy and fe.RandomPolicy is RandomPolicy
    assert fe.ZeroPolicy is ZeroPolicy and fe.Actor is Actor
