"""Configuration: overrides named after fields, clear ValueErrors naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from formation_envs import scenarios, simulate
from formation_envs.config import Gains, ObservationConfig, RewardWeights


def test_override_example_from_the_docs():
    poses = [(0.0, 0.5, 0.0), (-0.4, -0.3, 0.1), (0.4, -0.3, -0.1)]
    cfg = scenarios.get("triangle", gains={"gamma": 5.0, "k": 2.0}, dt=0.01,
                        initial_poses=poses, obstacles=[(1.5, 0.0, 0.2)])
    assert cfg.gains.gamma == 5.0 and cfg.gains.k == 2.0 and cfg.dt == 0.01
    assert cfg.gains.c0 == scenarios.get("triangle").gains.c0  # untouched fields kept
    np.testing.assert_array_equal(np.asarray(cfg.initial_poses), poses)
    assert cfg.obstacles == ((1.5, 0.0, 0.2),)
    cfg2 = scenarios.get("triangle", path={"amplitude": 0.0}, obstacle_activation=0.4,
                         v_max=np.inf, omega_max=np.inf)
    assert cfg2.path.amplitude == 0.0 and cfg2.v_max == np.inf
    hash(cfg2)  # configs are immutable and hashable


@pytest.mark.parametrize("overrides,field", [
    ({"gains": {"gamma": -1.0}}, "gains.gamma"),
    ({"gains": {"k": 0.0}}, "gains.k"),
    ({"gains": {"eps": np.nan}}, "gains.eps"),
    ({"gains": {"c0": np.inf}}, "gains.c0"),
    ({"gains": {"alpha": "fast"}}, "gains.alpha"),
    ({"gains": {"zeta": 1.0}}, "gains.zeta"),
    ({"dt": 0.0}, "dt"),
    ({"dt": -0.1}, "dt"),
    ({"substeps": 0}, "substeps"),
    ({"substeps": 1.5}, "substeps"),
    ({"v_max": -2.0}, "v_max"),
    ({"omega_max": np.nan}, "omega_max"),
    ({"initial_poses": np.zeros((2, 3))}, "initial_poses"),
    ({"initial_poses": np.zeros((3, 2))}, "initial_poses"),
    ({"initial_poses": [[0, 0, np.inf]] * 3}, "initial_poses"),
    ({"obstacles": [(1.0, 0.0)]}, "obstacles"),
    ({"obstacles": [(1.0, 0.0, -0.2)]}, "obstacles[0]"),
    ({"obstacles": [(-0.3, 0.9, 0.2)]}, "obstacles[0]"),  # covers robot 0's start
    ({"robot_radius": -0.1}, "robot_radius"),
    ({"max_cycles": 0}, "max_cycles"),
    ({"init_heading_noise": 4.0}, "init_heading_noise"),
    ({"rewards": {"tracking": -1.0}}, "rewards.tracking"),
    ({"rewards": {"tracking_far_share": 1.5}}, "rewards.tracking_far_share"),
    ({"rewards": {"tracking_far_scale": 0.0}}, "rewards.tracking_far_scale"),
    ({"observation": {"n_neighbors": 5}}, "observation.n_neighbors"),
    ({"observation": {"dtype": "float16"}}, "observation.dtype"),
    ({"invalid_actions": "ignore"}, "invalid_actions"),
    ({"path": {"wavelength": 0.0}}, "path.wavelength"),
    ({"path": {"bogus": 1.0}}, "path.bogus"),
    ({"formation": {"leader_weights": (1.0, -1.0, 1.0)}}, "formation.leader_weights"),
    ({"colour": "red"}, "colour"),
    ({"barrier": {"magnitude_limit": 10.5}}, "barrier.magnitude_limit"),
    ({"barrier": {"obstacles": "yes"}}, "barrier.obstacles"),
    ({"barrier": {"obstacle_margin": -0.01}}, "barrier.obstacle_margin"),
    ({"barrier": {"obstacle_margin": 1.5}}, "barrier.obstacle_margin"),
    ({"barrier": {"disturbance_bound": -0.1}}, "barrier.disturbance_bound"),
])
def test_invalid_configuration_names_the_field(overrides, field):
    with pytest.raises(ValueError) as info:
        scenarios.get("triangle", **overrides)
    assert str(info.value).startswith(field), str(info.value)


def test_unknown_scenario_and_bad_simulate_arguments():
    with pytest.raises(ValueError, match="unknown name 'hexagon'"):
        scenarios.get("hexagon")
    with pytest.raises(ValueError, match="steps"):
        simulate("triangle", steps=-3)
    with pytest.raises(ValueError, match="policy"):
        simulate("triangle", policy="greedy")


def test_groups_validate_on_their_own():
    with pytest.raises(ValueError, match="gains.gamma"):
        Gains(gamma=0.0)
    with pytest.raises(ValueError, match="rewards.progress"):
        RewardWeights(progress=np.nan)
    with pytest.raises(ValueError, match="observation.position_clip"):
        ObservationConfig(position_clip=-1.0)


def test_infinite_limits_are_refused_by_the_action_scale_only():
    cfg = scenarios.get("triangle", v_max=np.inf)
    with pytest.raises(ValueError, match="v_max / omega_max"):
        cfg.action_scale
    assert simulate(cfg, steps=3).poses.shape == (4, 3, 3)
