"""Vector envs: autoreset and per-index seeding equal single envs; SB3 VecEnv seeding; PPO."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from formation_envs.envs.vector import FormationVectorEnv


def _single_episode(seed, actions, max_cycles):
    env = gym.make("FormationEnvs/Triangle-v1", max_cycles=max_cycles)
    obs, _ = env.reset(seed=seed)
    out = [(obs, 0.0, False, False)]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append((obs, r, term, trunc))
        if term or trunc:
            break
    return out


def test_autoreset_and_seeding_match_single_envs():
    b, horizon = 3, 12
    envs = FormationVectorEnv("triangle", num_envs=b, max_cycles=5)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(horizon, b, 6)).astype(np.float32)
    obs, _ = envs.reset(seed=[20, 21, 22])
    rows = [(obs, np.zeros(b), np.zeros(b, bool), np.zeros(b, bool))]
    for a in actions:
        obs, r, term, trunc, _ = envs.step(a)
        rows.append((obs, r, term, trunc))
    for i in range(b):
        single = _single_episode(20 + i, actions[:, i], max_cycles=5)
        assert len(single) == 6
        for k, (o, r, term, trunc) in enumerate(single):
            np.testing.assert_array_equal(rows[k][0][i], o)
            assert rows[k][1][i] == pytest.approx(r, abs=1e-12)
            assert rows[k][2][i] == term and rows[k][3][i] == trunc
        # NEXT_STEP autoreset: step 6 resets (reward 0), then a fresh episode continues
        assert rows[6][1][i] == 0.0 and not rows[6][3][i]
        assert rows[11][3][i]  # the second episode truncates after another 5 steps


def test_seed_integer_and_partial_reset():
    a = FormationVectorEnv("triangle_obstacle", num_envs=4)
    b = FormationVectorEnv("triangle_obstacle", num_envs=4)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=[3, 4, 5, 6])
    np.testing.assert_array_equal(oa, ob)
    single = gym.make("FormationEnvs/TriangleObstacle-v1")
    np.testing.assert_array_equal(single.reset(seed=5)[0], oa[2])
    a.step(a.action_space.sample())
    mask = np.array([True, False, False, True])
    before = a.sim.pose.copy()
    obs, _ = a.reset(seed=[30, None, None, 33], options={"reset_mask": mask})
    np.testing.assert_array_equal(a.sim.pose[~mask], before[~mask])
    np.testing.assert_array_equal(obs[3], single.reset(seed=33)[0])


def test_vector_infos_follow_gymnasium_layout():
    envs = gym.make_vec("FormationEnvs/TriangleObstacle-v1", num_envs=2)
    envs.reset(seed=0)
    *_, info = envs.step(envs.action_space.sample())
    assert info["rho"].shape == (2, 3) and info["_rho"].all()
    assert info["F_refs"].shape == (2,) and info["clearance"].shape == (2, 3)
    assert info["reward_tracking"].shape == (2,) and info["_reward_tracking"].all()
    assert "reward_progress" in info and "rewards" not in info
    # every array is the caller's own: writing one changes no other, nor the next step's
    arrays = [v for v in info.values() if isinstance(v, np.ndarray)]
    assert all(v.flags.writeable for v in arrays)
    assert not any(np.shares_memory(a, b) for k, a in enumerate(arrays) for b in arrays[k + 1:])
    rho = info["rho"].copy()
    info["rho"][:] = -1.0
    info["_rho"][:] = False
    assert info["_clearance"].all() and (envs.unwrapped.sim.metrics()["rho"] == rho).all()


def test_sb3_vecenv_seeding_both_ways():
    pytest.importorskip("stable_baselines3")
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    def run(make):
        venv = make()
        obs = [venv.reset()]
        rng = np.random.default_rng(1)
        for _ in range(30):
            o, _r, _d, _infos = venv.step(rng.uniform(-1, 1, size=(venv.num_envs, 2)))
            obs.append(o)
        return np.stack(obs)

    def seeded():
        v = FormationSB3VecEnv("triangle", num_envs=3)
        v.seed(11)
        return v

    a = run(seeded)
    b = run(lambda: FormationSB3VecEnv("triangle", num_envs=3, seed=11))
    c = run(seeded)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert a.shape == (31, 9, 15)
    # copy b is seeded with seed + b * m, i.e. SB3's seed for its first row
    single = gym.make("FormationEnvs/Triangle-v1")
    np.testing.assert_array_equal(a[0, 3:6].reshape(-1), single.reset(seed=14)[0])


def test_sb3_vecenv_same_step_reset_and_terminal_observation():
    pytest.importorskip("stable_baselines3")
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    venv = FormationSB3VecEnv("triangle", num_envs=2, max_cycles=3, seed=0)
    venv.reset()
    for _k in range(3):
        _obs, rew, dones, infos = venv.step(np.zeros((6, 2)))
    assert dones.all() and rew.dtype == np.float32
    assert all(info["TimeLimit.truncated"] for info in infos)
    assert infos[4]["terminal_observation"].shape == (15,)
    assert venv.sim.steps.tolist() == [0, 0]  # reset in the same step


def test_ppo_runs_on_the_native_vecenv_with_a_seed(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    venv = VecMonitor(FormationSB3VecEnv("triangle", num_envs=2, max_cycles=50))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu",
                verbose=0, tensorboard_log=None)
    model.learn(total_timesteps=400)
    assert model.num_timesteps >= 384
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (6, 2)
