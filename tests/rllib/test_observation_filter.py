"""``baselines.policies.ObservationFilter`` against RLlib's own ``MeanStdFilter`` connector: the
statistics it reads from a connector state, and the filtered observations, must be RLlib's
bit for bit; its ``.npz`` runs no code and refuses what it cannot represent."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import gymnasium as gym
from ray.rllib.connectors.env_to_module.mean_std_filter import MeanStdFilter
from ray.rllib.env.single_agent_episode import SingleAgentEpisode

from baselines.policies import ObservationFilter, RLlibPredictor

AGENTS = ["robot_0", "robot_1", "robot_2"]
D = 7


def _connector(rng: np.random.Generator, pushes: int = 200) -> MeanStdFilter:
    """RLlib's connector after ``pushes`` observations per agent, each agent with its own
    scale and offset (so a mix-up of rows shows)."""
    space = gym.spaces.Box(-np.inf, np.inf, (D,), np.float32)
    connector = MeanStdFilter(multi_agent=True, clip_by_value=10.0)
    connector.input_observation_space = gym.spaces.Dict(dict.fromkeys(AGENTS, space))
    connector._init_new_filters()
    for i, agent in enumerate(AGENTS):
        scale = (1.0 + i) * np.linspace(0.1, 5.0, D)
        for _ in range(pushes):
            x = (rng.normal(size=D) * scale + 3.0 * i).astype(np.float32)
            connector._filters[agent](x, update=True)
    return connector


def _rllib_filtered(connector: MeanStdFilter, grid: np.ndarray) -> np.ndarray:
    """``(N, m, D)`` through RLlib's connector (its ``__call__`` on one-step episodes)."""
    out = np.empty_like(grid)
    for n in range(grid.shape[0]):
        for i, agent in enumerate(AGENTS):
            episode = SingleAgentEpisode(observations=[grid[n, i]], agent_id=agent)
            connector._update_stats = False
            connector(rl_module=None, batch={}, episodes=[episode])
            out[n, i] = episode.get_observations(-1)
    return out


def test_filter_matches_rllib_connector_bit_for_bit():
    rng = np.random.default_rng(0)
    connector = _connector(rng)
    flt = ObservationFilter.from_connector_state(connector.get_state())
    assert flt.agents == tuple(AGENTS) and flt.mean.shape == (3, D) and flt.clip == 10.0
    grid = (rng.normal(size=(5, 3, D)) * 20).astype(np.float32)  # some entries clip
    expected = _rllib_filtered(connector, grid)
    got = flt.apply(grid)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, expected)
    assert np.abs(got).max() == 10.0


def test_npz_round_trip_and_refusals(tmp_path):
    flt = ObservationFilter.from_connector_state(_connector(np.random.default_rng(1)).get_state())
    path = str(tmp_path / "observation_filter.npz")
    flt.save(path)
    again = ObservationFilter.load(path)
    grid = np.random.default_rng(2).normal(size=(4, 3, D)).astype(np.float32)
    np.testing.assert_array_equal(again.apply(grid), flt.apply(grid))
    assert again.agents == flt.agents and again.clip == flt.clip
    np.savez(tmp_path / "foreign.npz", mean=np.zeros((3, D)))
    with pytest.raises(ValueError, match="observation filter file"):
        ObservationFilter.load(str(tmp_path / "foreign.npz"))
    with pytest.raises(ValueError, match="no such file"):
        ObservationFilter.load(str(tmp_path / "missing.npz"))
    bad = ObservationFilter(flt.agents[:2], flt.mean, flt.std, flt.clip)
    bad.save(str(tmp_path / "bad.npz"))
    with pytest.raises(ValueError, match="do not fit 2 agents"):
        ObservationFilter.load(str(tmp_path / "bad.npz"))


def test_state_without_scaling_is_refused():
    state = _connector(np.random.default_rng(3)).get_state()
    state["robot_1"]["de_std_to_one"] = False
    with pytest.raises(ValueError, match="robot_1: only a flat MeanStdFilter"):
        ObservationFilter.from_connector_state(state)


def test_predictor_refuses_a_filter_for_another_team():
    flt = ObservationFilter.from_connector_state(_connector(np.random.default_rng(4)).get_state())
    space = gym.spaces.Box(-1, 1, (D,), np.float32)
    with pytest.raises(ValueError, match="serves 3 robots, the scenario has 4"):
        RLlibPredictor({"shared": object()}, ["shared"] * 4, space, space, flt)
