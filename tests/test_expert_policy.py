"""ExpertPolicy: computed from observations alone, it reproduces simulate() through every
view and solves the paper's two scenarios."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import formation_envs as fe
from formation_envs import ExpertPolicy, simulate

F64 = {"observation": {"dtype": "float64"}}


def _run_parallel(env, policy, seed, steps):
    obs, _ = env.reset(seed=seed)
    poses = [env.sim.pose[0].copy()]
    for _ in range(steps):
        batch = np.stack([obs[a] for a in env.possible_agents])
        actions = policy.predict(batch)[0]
        obs, *_ = env.step(dict(zip(env.possible_agents, actions, strict=True)))
        poses.append(env.sim.pose[0].copy())
        if not env.agents:
            break
    return np.stack(poses)


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "wedge_waypoints"])
def test_parallel_env_with_expert_reproduces_simulate(name):
    traj = simulate(name, seed=5)
    env = fe.parallel_env(name, **F64)
    poses = _run_parallel(env, ExpertPolicy(env), seed=5, steps=len(traj) - 1)
    assert poses.shape == traj.poses.shape
    np.testing.assert_allclose(poses, traj.poses, rtol=0, atol=1e-9)


def test_float32_observations_stay_close_to_simulate():
    traj = simulate("triangle", seed=2)
    env = fe.parallel_env("triangle")
    poses = _run_parallel(env, ExpertPolicy(env), seed=2, steps=len(traj) - 1)
    assert np.abs(poses[:, :, :2] - traj.poses[:, :, :2]).max() < 1e-3


def test_gym_view_joint_actions_reproduce_simulate():
    traj = simulate("triangle_obstacle", seed=1)
    env = gym.make("FormationEnvs/TriangleObstacle-v1", **F64)
    policy = ExpertPolicy(env)
    obs, _ = env.reset(seed=1)
    for k in range(len(traj) - 1):
        action = policy.predict(obs)[0]
        assert action.shape == (6,)
        obs, _r, term, _trunc, _ = env.step(action)
        np.testing.assert_allclose(env.unwrapped.sim.pose[0], traj.poses[k + 1], atol=1e-9)
    assert term


def test_vector_env_batch_matches_single_episodes():
    envs = gym.make_vec("FormationEnvs/Triangle-v1", num_envs=3, **F64)
    policy = ExpertPolicy(envs)
    obs, _ = envs.reset(seed=10)
    trajs = [simulate("triangle", seed=10 + i) for i in range(3)]
    for k in range(50):
        actions = policy.predict(obs)[0]
        assert actions.shape == (3, 6)
        obs, *_ = envs.step(actions)
        for i in range(3):
            np.testing.assert_allclose(envs.unwrapped.sim.pose[i], trajs[i].poses[k + 1], atol=1e-9)


def test_sb3_vecenv_rows_and_vecnormalize():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import VecNormalize

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    venv = FormationSB3VecEnv("triangle", num_envs=2, **F64)
    venv.seed(4)
    obs = venv.reset()
    expert = ExpertPolicy(venv)
    normed = VecNormalize(FormationSB3VecEnv("triangle", num_envs=2, **F64), norm_reward=False)
    normed.seed(4)
    nobs = normed.reset()
    for _ in range(30):
        a = expert.predict(obs)[0]
        assert a.shape == (6, 2)
        # through VecNormalize the expert unnormalises the observation first
        np.testing.assert_allclose(ExpertPolicy(normed).predict(nobs)[0], a, atol=1e-4)
        obs, *_ = venv.step(a)
        nobs, *_ = normed.step(a)


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle"])
def test_expert_solves_the_papers_scenarios_through_the_env(name):
    for seed in range(3):
        env = fe.parallel_env(name)
        policy = ExpertPolicy(env)
        obs, infos = env.reset(seed=seed)
        min_clear, collisions = np.inf, 0
        while env.agents:
            batch = np.stack([obs[a] for a in env.agents])
            obs, _rew, term, _trunc, infos = env.step(
                dict(zip(env.agents, policy.predict(batch)[0], strict=True)))
            for info in infos.values():
                collisions += info["reward_obstacle_collision"] < 0
                collisions += info["reward_robot_collision"] < 0
                min_clear = min(min_clear, info.get("clearance", np.inf))
        assert all(term.values()), "episode must end with the leader at the end of its path"
        assert infos["robot_0"]["F_robots"] < 0.01  # formation reached
        assert collisions == 0 and min_clear > 0


def test_expert_rejects_foreign_envs_and_bad_shapes():
    with pytest.raises(ValueError, match="formation_envs environment"):
        ExpertPolicy(gym.make("CartPole-v1"))
    policy = ExpertPolicy(fe.parallel_env("triangle"))
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros(7))
    assert policy.predict(np.zeros((4, policy.layout.size)))[0].shape == (4, 2)


def test_parallel_env_observation_dict_gives_an_action_dict():
    """predict({agent: obs}) -> {agent: action}, stepping the env like simulate() does."""
    traj = simulate("triangle_obstacle", seed=3)
    env = fe.parallel_env("triangle_obstacle", **F64)
    policy = ExpertPolicy(env)
    obs, _ = env.reset(seed=3)
    for k in range(40):
        actions, state = policy.predict(obs)
        assert state is None and list(actions) == env.agents
        assert all(a.shape == (2,) and a.dtype == np.float64 for a in actions.values())
        obs, *_ = env.step(actions)
        np.testing.assert_allclose(env.sim.pose[0], traj.poses[k + 1], rtol=0, atol=1e-9)
    assert policy({}) == {}
    with pytest.raises(ValueError, match="joint"):
        ExpertPolicy(gym.make("FormationEnvs/Triangle-v1")).predict(obs)
