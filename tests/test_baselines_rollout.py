"""baselines.rollout: the batched loop reproduces simulate() episode by episode, freezes
finished episodes, and its metrics are the paper's."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.rollout import load_rollout, run_episodes
from baselines.stats import aggregate
from formation_envs import scenarios, simulate
from formation_envs.actors import ExpertPolicy, RandomPolicy, ZeroPolicy
from formation_envs.metrics import METRICS, episode_metrics, paper_metrics
from formation_envs.rollout import TRAJECTORY_ARRAYS

# batching changes the formation function's rounding at the 1e-16 level only
TOL = {"rtol": 1e-12, "atol": 1e-12}


def _assert_same_trajectory(traj, ref):
    assert len(traj) == len(ref)
    assert traj.terminated_at == ref.terminated_at and traj.refinements == ref.refinements
    for name, array in ref.arrays().items():
        np.testing.assert_allclose(traj.arrays()[name], array, err_msg=name, **TOL)


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle"])
def test_expert_episodes_equal_simulate(name):
    cfg = scenarios.get(name)
    ro = run_episodes(cfg, ExpertPolicy(cfg), 4, seed=7, batch_size=3)  # two batches: 3 + 1
    assert ro.seeds.tolist() == [7, 8, 9, 10]
    for k in range(4):
        _assert_same_trajectory(ro.trajectory(k), simulate(cfg, seed=7 + k))


def test_random_policy_episodes_equal_simulate():
    cfg = scenarios.get("triangle", max_cycles=80)
    ro = run_episodes(cfg, RandomPolicy(), 3, seed=2)
    for k in range(3):
        _assert_same_trajectory(ro.trajectory(k), simulate(cfg, policy="random", seed=2 + k))


def test_finished_episodes_are_frozen_and_padded():
    cfg = scenarios.get("triangle")
    ro = run_episodes(cfg, ExpertPolicy(cfg), 5, seed=0)
    lengths = ro.lengths
    assert lengths.min() < lengths.max()  # episodes end at different steps
    for k in range(5):
        t = lengths[k]
        assert np.isfinite(ro.arrays["poses"][k, :t]).all()
        assert np.isnan(ro.arrays["poses"][k, t:]).all()
        assert ro.terminated_at[k] == t - 1
    assert set(ro.arrays) == set(TRAJECTORY_ARRAYS) - {"clearance"}  # no obstacles here


def test_metrics_reproduce_paper_metrics_on_triangle():
    """The core issue's numbers (python -m formation_envs, seed 0) through the rollout loop."""
    ref = paper_metrics(simulate("triangle", seed=0))
    cfg = scenarios.get("triangle")
    met = run_episodes(cfg, ExpertPolicy(cfg), 1, seed=0).metrics()[0]
    assert met["steps"] == ref["steps"] == 349
    assert met["time_to_finish"] == pytest.approx(ref["time_to_finish_s"], abs=1e-12)
    assert met["tail_tracking_error"] == pytest.approx(ref["tail_max_rho_m"], rel=1e-12)
    assert met["final_reference_formation_error"] == pytest.approx(ref["final_F_refs"], abs=1e-15)
    assert met["min_robot_separation"] == pytest.approx(ref["min_robot_separation_m"], rel=1e-12)
    # the values printed in the core issue
    assert met["time_to_finish"] == pytest.approx(17.45)
    assert met["tail_tracking_error"] == pytest.approx(0.05142, rel=1e-3)
    assert met["min_robot_separation"] == pytest.approx(0.9431, rel=1e-3)
    assert met["final_reference_formation_error"] < 1e-12
    assert met["tail_tracking_error"] < scenarios.get("triangle").gains.c0 / 5.0  # c0 / gamma


def test_metric_definitions_on_a_recorded_episode():
    cfg = scenarios.get("triangle_obstacle")
    traj = simulate(cfg, seed=3)
    ep = run_episodes(cfg, ExpertPolicy(cfg), 1, seed=3).metrics()[0]
    assert ep["return"] == pytest.approx(traj.rewards.mean(axis=1).sum(), rel=1e-12)
    assert ep["mean_tracking_error"] == pytest.approx(traj.rho.mean(), rel=1e-12)
    assert ep["mean_robot_formation_error"] == pytest.approx(traj.F_robots.mean(), rel=1e-12)
    assert ep["path_progress"] == 1.0 and ep["obstacle_collisions"] == 0
    assert ep["min_obstacle_clearance"] == pytest.approx(traj.clearance.min(), rel=1e-12)
    u = traj.controls[:-1] / np.array([cfg.v_max, cfg.omega_max])
    assert ep["control_effort"] == pytest.approx((0.5 * (u**2).sum(-1)).mean(), rel=1e-12)
    # the return is what the Gymnasium view's rewards add up to
    import gymnasium as gym

    env = gym.make("FormationEnvs/TriangleObstacle-v1", observation={"dtype": "float64"})
    obs, _ = env.reset(seed=3)
    policy, total, done = ExpertPolicy(env), 0.0, False
    while not done:
        obs, r, term, trunc, _ = env.step(policy.predict(obs)[0])
        total += r
        done = term or trunc
    assert ep["return"] == pytest.approx(total, rel=1e-9)


def test_collisions_and_unfinished_episodes():
    # robots that stand still never finish
    cfg = scenarios.get("triangle_obstacle", max_cycles=40)
    ep = run_episodes(cfg, ZeroPolicy(), 1, seed=0).metrics()[0]
    assert ep["time_to_finish"] is None and ep["steps"] == 40 and ep["path_progress"] < 1
    assert ep["control_effort"] == 0.0
    # clearance < 0 after a step counts as a collision (sample 0 is the start)
    arrays = {"rho": np.zeros((3, 1)), "leader_s": np.zeros(3), "F_refs": np.zeros(3),
              "F_robots": np.zeros(3), "rewards": np.zeros((3, 1)), "controls": np.zeros((3, 1, 2)),
              "poses": np.zeros((3, 1, 3)), "clearance": np.array([[0.1], [-0.01], [-0.02]])}
    one = scenarios.get("triangle")
    met = episode_metrics(arrays, one, None)
    assert met["obstacle_collisions"] == 2 and met["min_obstacle_clearance"] == -0.02
    assert met["min_robot_separation"] is None
    agg = aggregate([met, met])
    assert set(agg) == {*METRICS, "finish_rate", "contact_share"}
    assert agg["finish_rate"]["mean"] == 0.0 and agg["contact_share"]["mean"] == 1.0
    assert agg["time_to_finish"]["n"] == 0 and agg["time_to_finish"]["mean"] is None


def test_trajectory_file_round_trip(tmp_path):
    cfg = scenarios.get("triangle_obstacle", dt=0.1, max_cycles=60)
    ro = run_episodes(cfg, ExpertPolicy(cfg), 3, seed=1)
    path = tmp_path / "traj.npz"
    ro.save(path, {"dt": 0.1, "max_cycles": 60})
    back = load_rollout(path)
    assert back.config == cfg
    np.testing.assert_array_equal(back.lengths, ro.lengths)
    for name in ro.arrays:
        np.testing.assert_array_equal(back.arrays[name], ro.arrays[name])
    with np.load(path) as data:
        assert {*TRAJECTORY_ARRAYS, "lengths", "seeds"} <= set(data.files)
        assert data["poses"].shape == (3, ro.lengths.max(), 3, 3)


def test_bad_arguments():
    cfg = scenarios.get("triangle")
    for kwargs, match in (({"episodes": 0}, "episodes"), ({"episodes": 1, "seed": -1}, "seed"),
                          ({"episodes": 1, "batch_size": 0}, "batch_size")):
        with pytest.raises(ValueError, match=match):
            run_episodes(cfg, ExpertPolicy(cfg), **kwargs)
