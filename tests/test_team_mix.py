"""``baselines.team_mix.TeamMixVecEnv`` and ``team_sizes``: rows of several team sizes in one
SB3 VecEnv. Oracle: each part stepped on its own (a separate FormationSB3VecEnv with the
seeds SB3 gives its rows) must give exactly the mixed VecEnv's rows."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecMonitor

from baselines.overrides import make_config
from baselines.sb3_train import make_envs
from baselines.team_mix import TeamMixVecEnv
from baselines.training_config import check_team_sizes, team_configs, validate
from formation_envs.envs.sb3 import FormationSB3VecEnv

#: One observation layout for every team size (the generalist's).
PADDED = {"init_position_noise": 0.05, "max_cycles": 40,
          "observation": {"n_neighbors": 8, "neighbor_mask": True, "n_obstacles": 3}}
SIZES = (3, 5)
COPIES = 2


def _part(m: int) -> FormationSB3VecEnv:
    return FormationSB3VecEnv(make_config("procedural", {**PADDED, "procedural": {"m": m}}),
                              num_envs=COPIES)


def test_rows_equal_each_team_stepped_alone():
    mix = TeamMixVecEnv([_part(m) for m in SIZES])
    alone = [_part(m) for m in SIZES]
    assert mix.num_envs == COPIES * sum(SIZES)
    mix.seed(7)
    obs = mix.reset()
    offset, expected = 0, []
    for part in alone:  # SB3's seeding: row r of the whole VecEnv gets 7 + r
        part.seed(7 + offset)
        expected.append(part.reset())
        offset += part.num_envs
    np.testing.assert_array_equal(obs, np.concatenate(expected))
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(45):  # past max_cycles: every copy truncates and resets once
        actions = rng.uniform(-1, 1, (mix.num_envs, 2)).astype(np.float32)
        obs, rewards, dones, infos = mix.step(actions)
        cut = np.cumsum([0] + [p.num_envs for p in alone])
        for k, part in enumerate(alone):
            o, r, d, i = part.step(actions[cut[k]:cut[k + 1]])
            np.testing.assert_array_equal(obs[cut[k]:cut[k + 1]], o)
            np.testing.assert_array_equal(rewards[cut[k]:cut[k + 1]], r)
            np.testing.assert_array_equal(dones[cut[k]:cut[k + 1]], d)
            for got, want in zip(infos[cut[k]:cut[k + 1]], i, strict=True):
                assert got.keys() == want.keys()
                if "terminal_observation" in want:
                    np.testing.assert_array_equal(got["terminal_observation"],
                                                  want["terminal_observation"])
        ended += int(dones.sum())
    assert ended >= mix.num_envs


def test_per_index_calls_reach_the_part_holding_the_row():
    mix = TeamMixVecEnv([_part(m) for m in SIZES])
    rows = [0, 6, 3, mix.num_envs - 1]  # part 0 has 6 rows (2 copies of 3), part 1 has 10
    assert mix.get_attr("agent", rows) == ["robot_0", "robot_0", "robot_0", "robot_4"]
    mix.set_attr("note", "x", [7])
    assert mix.get_attr("note", [7]) == ["x"]
    with pytest.raises(AttributeError):
        mix.get_attr("note", [8])
    assert mix.env_is_wrapped(VecMonitor, [1, 9]) == [False, False]
    with pytest.raises(IndexError, match="out of range"):
        mix.get_attr("agent", [mix.num_envs])


def test_different_layouts_are_refused_with_the_fix():
    plain = {"init_position_noise": 0.05}
    parts = [FormationSB3VecEnv(make_config("procedural", {**plain, "procedural": {"m": m}}))
             for m in SIZES]
    with pytest.raises(ValueError, match="observation.neighbor_mask=true"):
        TeamMixVecEnv(parts)
    with pytest.raises(ValueError, match="at least one"):
        TeamMixVecEnv([])


def test_team_sizes_config():
    cfg = validate({"version": 1, "algo": "ppo", "scenario": "procedural", "env": PADDED,
                    "team_sizes": [3, 5], "n_envs": COPIES})
    assert [c.m for c in team_configs(cfg)] == [3, 5]
    env, vn = make_envs(cfg, seed=3)
    assert env.num_envs == COPIES * 8 and vn is not None
    env.close()
    assert check_team_sizes(None) == []
    for bad, match in (([3, 3], "each size once"), ([1], r"team_sizes\[\]"), ("3", "a list")):
        with pytest.raises(ValueError, match=match):
            check_team_sizes(bad)
    fixed = validate({"version": 1, "algo": "ppo", "scenario": "triangle", "team_sizes": [3, 4]})
    with pytest.raises(ValueError, match="team_sizes: only a generated scenario"):
        team_configs(fixed)


# -- env_variants: one scenario, its config varied (the obstacle moved) ------------------------

#: The obstacle of triangle_obstacle moved off the path, either side (nominal: (1, 0, 0.2)).
MOVED = [{"obstacles": [[1.0, 0.25, 0.2]]}, {"obstacles": [[1.2, -0.25, 0.2]]}]
SHORT = {"max_cycles": 30}


def _variant_cfg(**extra):
    return validate({"version": 1, "algo": "ppo", "scenario": "triangle_obstacle", "env": SHORT,
                     "env_variants": MOVED, "n_envs": COPIES, **extra})


def test_env_variants_rows_equal_each_variant_stepped_alone():
    cfg = _variant_cfg()
    configs = team_configs(cfg)
    assert [c.obstacles for c in configs] == [((1.0, 0.25, 0.2),), ((1.2, -0.25, 0.2),)]
    assert all(c.max_cycles == 30 for c in configs)  # env's overrides under each variant's
    env, _ = make_envs({**cfg, "vecnormalize": {}}, seed=11)
    alone = [FormationSB3VecEnv(make_config("triangle_obstacle", {**SHORT, **v}),
                                num_envs=COPIES) for v in MOVED]
    obs = env.reset()
    offset, expected = 0, []
    for part in alone:
        part.seed(11 + offset)
        expected.append(part.reset())
        offset += part.num_envs
    np.testing.assert_array_equal(obs, np.concatenate(expected))
    rng = np.random.default_rng(1)
    cut = np.cumsum([0] + [p.num_envs for p in alone])
    for _ in range(35):  # past max_cycles: each copy truncates and resets
        actions = rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
        obs, rewards, dones, _ = env.step(actions)
        for k, part in enumerate(alone):
            o, r, d, _ = part.step(actions[cut[k]:cut[k + 1]])
            np.testing.assert_array_equal(obs[cut[k]:cut[k + 1]], o)
            np.testing.assert_array_equal(rewards[cut[k]:cut[k + 1]], r)
            np.testing.assert_array_equal(dones[cut[k]:cut[k + 1]], d)
    # the moved obstacle is what the robots observe: the variants' first observations differ
    assert not np.array_equal(expected[0], expected[1])
    env.close()


def test_env_variants_config_errors_name_the_entry():
    for bad, match in (("x", "a list of override mappings"), ([{}], r"env_variants\[0\]"),
                       ([{"max_cycles": 10}, 3], r"env_variants\[1\]")):
        with pytest.raises(ValueError, match=match):
            _variant_cfg(env_variants=bad)
    with pytest.raises(ValueError, match="not both"):
        validate({"version": 1, "algo": "ppo", "scenario": "procedural", "team_sizes": [3, 4],
                  "env_variants": MOVED})
    off_arena = _variant_cfg(env_variants=[{"obstacles": [[1.0, 0.0, -0.2]]}])
    with pytest.raises(ValueError, match=r"env_variants\[0\]: .*obstacles"):
        team_configs(off_arena)
