"""CAPS-regularised PPO (``ppo_caps``) against stable-baselines3's PPO and hand-built rollouts.

Oracles: SB3's own ``PPO`` (with both weights 0 the update must be its update, parameter
for parameter), a rollout buffer filled with observations that encode their own step and
row (the pairing must find the next step of the same row and nothing across an episode
start), and the deployed policy's ``predict`` (the CAPS distances recomputed from the
actions the env receives).
"""

from __future__ import annotations

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from gymnasium import spaces  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from baselines.algos import algo_class, sb3_kwargs  # noqa: E402
from baselines.caps_ppo import CAPSPPO, CAPSRolloutBuffer  # noqa: E402
from formation_envs.envs.sb3 import FormationSB3VecEnv  # noqa: E402

SMALL = dict(n_steps=16, batch_size=32, n_epochs=2, device="cpu", seed=3)
GSDE = dict(use_sde=True, sde_sample_freq=4,
            policy_kwargs=dict(net_arch=dict(pi=[16], vf=[16]), log_std_init=-2.0,
                               squash_output=True))


def _params(model) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


@pytest.mark.parametrize("kwargs", [{}, GSDE, dict(target_kl=0.001)],
                         ids=["gaussian", "gsde_squashed", "target_kl"])
def test_zero_weights_are_sb3_ppo_update_for_update(kwargs):
    models = []
    for cls in (PPO, CAPSPPO):
        env = FormationSB3VecEnv("triangle", num_envs=2, seed=5)
        model = cls("MlpPolicy", env, **SMALL, **kwargs)
        model.learn(total_timesteps=3 * 16 * env.num_envs)
        models.append(model)
    ref, caps = models
    assert caps.num_timesteps == ref.num_timesteps
    assert caps._n_updates == ref._n_updates
    for a, b in zip(_params(ref), _params(caps), strict=True):
        np.testing.assert_array_equal(a, b)


def _encoded_buffer(n_steps: int, n_envs: int, starts: np.ndarray) -> CAPSRolloutBuffer:
    """A full buffer whose observation at (step t, row e) is (t, e, 7)."""
    obs_space = spaces.Box(-np.inf, np.inf, (3,), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    buf = CAPSRolloutBuffer(n_steps, obs_space, act_space, device="cpu", n_envs=n_envs)
    for t in range(n_steps):
        obs = np.array([[t, e, 7.0] for e in range(n_envs)], dtype=np.float32)
        buf.add(obs, np.zeros((n_envs, 2), np.float32), np.zeros(n_envs, np.float32),
                starts[t].astype(np.float32), th.zeros(n_envs), th.zeros(n_envs))
    return buf


def test_buffer_pairs_each_row_with_its_next_step_within_an_episode():
    n_steps, n_envs = 6, 3
    starts = np.zeros((n_steps, n_envs), dtype=bool)
    starts[0] = True
    starts[3, 1] = True  # row 1's second episode starts at step 3
    starts[5, 2] = True
    buf = _encoded_buffer(n_steps, n_envs, starts)
    seen = 0
    for batch in buf.get(batch_size=4):
        for obs, nxt, valid in zip(batch.observations.numpy(), batch.next_observations.numpy(),
                                   batch.next_valid.numpy(), strict=True):
            t, e = int(obs[0]), int(obs[1])
            expected = t + 1 < n_steps and not starts[t + 1, e]
            assert valid == float(expected), (t, e)
            if expected:
                np.testing.assert_array_equal(nxt, [t + 1, e, 7.0])
            seen += 1
    assert seen == n_steps * n_envs
    buf.reset()
    assert buf.next_observations is None


def test_caps_distances_match_the_deployed_actions():
    env = FormationSB3VecEnv("triangle", num_envs=2, seed=1)
    model = CAPSPPO("MlpPolicy", env, caps_temporal=1.0, caps_spatial=1.0, caps_sigma=0.3,
                    **SMALL, **GSDE)
    model.learn(total_timesteps=16 * env.num_envs)  # one full rollout, one update
    batch = next(model.rollout_buffer.get(batch_size=None))
    th.manual_seed(11)
    temporal, spatial = model._caps_terms(batch)
    # the same distances from predict(): the env's actions, mapped back to [-1, 1]
    low, high = env.action_space.low, env.action_space.high

    def mu(obs: np.ndarray) -> np.ndarray:
        act, _ = model.predict(obs, deterministic=True)
        return 2.0 * (act - low) / (high - low) - 1.0

    obs = batch.observations.numpy()
    d_next = np.linalg.norm(mu(obs) - mu(batch.next_observations.numpy()), axis=1)
    valid = batch.next_valid.numpy()
    assert valid.sum() > 0 and valid.sum() < len(valid)
    np.testing.assert_allclose(temporal.item(), (d_next * valid).sum() / valid.sum(),
                               rtol=1e-4)
    th.manual_seed(11)  # the temporal term draws nothing: the same noise as _caps_terms'
    noisy = obs + 0.3 * th.randn_like(batch.observations).numpy()
    np.testing.assert_allclose(spatial.item(),
                               np.linalg.norm(mu(obs) - mu(noisy), axis=1).mean(), rtol=1e-4)


def test_temporal_term_smooths_the_action_map():
    """The same seed and rollouts with a heavy temporal weight: consecutive actions of the
    deployed policy differ less than without it."""
    gaps = {}
    for weight in (0.0, 20.0):
        env = FormationSB3VecEnv("triangle", num_envs=2, seed=2)
        model = CAPSPPO("MlpPolicy", env, caps_temporal=weight, n_steps=64, batch_size=64,
                        n_epochs=4, device="cpu", seed=0, **GSDE)
        model.learn(total_timesteps=4 * 64 * env.num_envs)
        batch = next(model.rollout_buffer.get(batch_size=None))
        with th.no_grad():
            mu = model._mean_action(batch.observations)
            mu_next = model._mean_action(batch.next_observations)
        valid = batch.next_valid.numpy() > 0
        gaps[weight] = float(np.linalg.norm((mu - mu_next).numpy(), axis=1)[valid].mean())
    assert gaps[20.0] < 0.5 * gaps[0.0], gaps


@pytest.mark.parametrize("key,value,message", [
    ("caps_temporal", -0.1, r"hyperparams.caps_temporal: must lie in \[0, inf\), got -0.1"),
    ("caps_spatial", float("nan"), "hyperparams.caps_spatial: expected a finite number, got nan"),
    ("caps_sigma", 0.0, r"hyperparams.caps_sigma: must lie in \(0, inf\), got 0"),
    ("caps_sigma", "wide", "hyperparams.caps_sigma: expected a real number, got 'wide'"),
])
def test_bad_caps_settings_name_the_field(key, value, message):
    env = FormationSB3VecEnv("triangle", num_envs=1)
    with pytest.raises(ValueError, match=message):
        algo_class("ppo_caps")("MlpPolicy", env, device="cpu",
                               **sb3_kwargs("ppo_caps", {key: value}, env.num_envs))


def test_unknown_keyword_and_own_buffer_are_refused():
    with pytest.raises(ValueError, match="hyperparams.caps_weight: unknown for CAPSPPO"):
        sb3_kwargs("ppo_caps", {"caps_weight": 1.0}, 3)
    env = FormationSB3VecEnv("triangle", num_envs=1)
    with pytest.raises(ValueError, match="rollout_buffer_class"):
        CAPSPPO("MlpPolicy", env, rollout_buffer_class=CAPSRolloutBuffer, device="cpu")
