"""TorchRL clients: ``PettingZooWrapper(parallel_env(...))`` and ``GymEnv(id)``.

Oracles: TorchRL's own ``check_env_specs`` (specs against real rollouts), and the
environment itself: every rollout is replayed with the same seed and actions on the
plain PettingZoo / Gymnasium env, and TorchRL's tensors must equal what that env
returns (float32 casts aside). The reward terms must arrive as flat info entries
``reward_<term>`` whose sum is the reward (the documented contract).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe
from formation_envs.rewards import REWARD_TERMS

torchrl = pytest.importorskip("torchrl")
torch = pytest.importorskip("torch")
from torchrl.envs import GymEnv, GymWrapper, PettingZooWrapper, default_info_dict_reader  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

REWARD_KEYS = [f"reward_{t}" for t in REWARD_TERMS]
STEPS = 6


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle"])
def test_pettingzoo_wrapper_specs_rollout_and_flat_reward_terms(name):
    env = PettingZooWrapper(fe.parallel_env(name), seed=0)
    check_env_specs(env)
    (group, agents), = env.group_map.items()
    assert agents == [f"robot_{i}" for i in range(3)]
    info_keys = set(env.observation_spec[group, "info"].keys())
    assert set(REWARD_KEYS) <= info_keys and {"rho", "F_refs", "path_progress"} <= info_keys

    torch.manual_seed(0)
    td = env.rollout(STEPS, auto_reset=False, tensordict=env.reset(seed=5))
    assert td.batch_size == (STEPS,)
    reward = td["next", group, "reward"].squeeze(-1)  # (T, m)
    terms = torch.stack([td["next", group, "info", k] for k in REWARD_KEYS])  # (K, T, m)
    torch.testing.assert_close(terms.sum(0), reward, rtol=1e-5, atol=1e-5)

    plain = fe.parallel_env(name)
    obs, _ = plain.reset(seed=5)
    np.testing.assert_allclose(td[group, "observation"][0].numpy(), np.stack(list(obs.values())))
    for k in range(STEPS):
        actions = dict(zip(agents, td[group, "action"][k].numpy(), strict=True))
        obs, rew, _term, _trunc, infos = plain.step(actions)
        nxt = td["next", group][k]
        np.testing.assert_allclose(nxt["observation"].numpy(), np.stack([obs[a] for a in agents]))
        np.testing.assert_allclose(nxt["reward"].squeeze(-1).numpy(), [rew[a] for a in agents], rtol=1e-6)
        for key in [*REWARD_KEYS, "rho", "F_robots"]:
            np.testing.assert_allclose(nxt["info", key].numpy(), [infos[a][key] for a in agents],
                                       rtol=1e-6, atol=1e-7, err_msg=key)


def _check_gym_rollout(env):
    env.set_info_dict_reader(default_info_dict_reader())  # every info key, specs from the first info
    check_env_specs(env)
    torch.manual_seed(0)
    td = env.rollout(STEPS, auto_reset=False, tensordict=env.reset(seed=9))
    reward = td["next", "reward"].squeeze(-1)
    terms = torch.stack([td["next", k].reshape(STEPS) for k in REWARD_KEYS])
    torch.testing.assert_close(terms.sum(0).to(reward.dtype), reward, rtol=1e-5, atol=1e-5)

    plain = gym.make("FormationEnvs/Triangle-v1")
    obs, _ = plain.reset(seed=9)
    np.testing.assert_allclose(td["observation"][0].numpy(), obs)
    for k in range(STEPS):
        obs, r, *_, info = plain.step(td["action"][k].numpy())
        np.testing.assert_allclose(td["next", "observation"][k].numpy(), obs)
        assert float(td["next", "reward"][k]) == pytest.approx(r, rel=1e-6, abs=1e-7)
        assert float(td["next", "reward_tracking"][k]) == pytest.approx(info["reward_tracking"], rel=1e-6)


def test_gym_wrapper_of_gym_make_specs_rollout_and_info_reader():
    _check_gym_rollout(GymWrapper(gym.make("FormationEnvs/Triangle-v1")))


# TorchRL's GymEnv passes frameskip=1 and drops it only when the TypeError's text contains
# Python's own words "unexpected keyword argument 'frameskip'" (ACCEPTED_TYPE_ERRORS in
# torchrl/envs/libs/gym.py): UnknownConfigKeyError's message says so.
def test_gym_env_specs_rollout_and_info_reader():
    _check_gym_rollout(GymEnv("FormationEnvs/Triangle-v1"))


@pytest.mark.parametrize(("make", "key"), [
    (lambda: gym.make("FormationEnvs/Triangle-v1", frameskip=2), "frameskip"),
    # GymEnv adds its own frameskip=1 probe after the user's keywords
    (lambda: GymEnv("FormationEnvs/Triangle-v1", bogus_key=1), "bogus_key"),
])
def test_unknown_keyword_is_type_and_value_error_naming_allowed_keys(make, key):
    with pytest.raises(TypeError) as err:
        make()
    assert isinstance(err.value, ValueError)
    msg = str(err.value)
    # the bad key is named as the unknown one (Gymnasium appends the kwargs afterwards)
    assert msg.index(key) < msg.index("unknown configuration key")
    assert "max_cycles" in msg and "dt" in msg  # the allowed keys are listed
