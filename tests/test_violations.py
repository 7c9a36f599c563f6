"""The Robotarium-style violation counts (formation_envs.metrics.rps_violations) on
hand-built trajectories with known counts, and how old result files without them read."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from formation_envs.metrics import (
    LOWER_IS_BETTER,
    METRICS,
    VIOLATION_METRICS,
    episode_metrics,
    rps_violations,
)

#: rps's constants: boundaries [-1.6, -1, 3.2, 2] as (x_min, x_max, y_min, y_max).
RPS = {"arena": (-1.6, 1.6, -1.0, 1.0), "robot_diameter": 0.11, "wheel_radius": 0.016,
       "base_length": 0.105, "wheel_speed_limit": 0.2 / 0.016}
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _still(t: int, xy: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """``t`` samples of robots standing at ``xy``, zero controls."""
    poses = np.zeros((t, len(xy), 3))
    poses[:, :, :2] = np.asarray(xy, dtype=float)
    return poses, np.zeros((t, len(xy), 2))


def test_the_counts_are_metrics_lower_is_better():
    assert set(VIOLATION_METRICS) <= set(METRICS) and set(VIOLATION_METRICS) <= LOWER_IS_BETTER


def test_a_robot_outside_for_three_iterations():
    poses, controls = _still(8, [(0.0, 0.0), (0.5, 0.5)])
    poses[2:5, 0, 0] = 1.7  # samples 2, 3, 4 outside x_max = 1.6
    poses[3, 1, 1] = -1.2   # a second robot outside at sample 3: still one iteration
    poses[7, 0, 0] = 9.0    # the last sample starts no iteration
    out = rps_violations(poses, controls, **RPS)
    assert out == {"boundary_violations": 3, "collision_violations": 0, "actuator_violations": 0}
    poses[5, 0, 0] = 1.6  # on the edge is inside (rps: strictly outside)
    assert rps_violations(poses, controls, **RPS)["boundary_violations"] == 3
    assert rps_violations(poses, controls, **{**RPS, "arena": None})["boundary_violations"] == 0


def test_a_pair_at_exactly_one_diameter_collides():
    d = 0.125  # exact in binary: the distance is exactly one diameter
    poses, controls = _still(5, [(0.0, 0.0), (d, 0.0), (0.0, 0.5)])
    out = rps_violations(poses, controls, **{**RPS, "robot_diameter": d})
    assert out["collision_violations"] == 4
    poses[1:, 1, 0] = d + 1e-9
    assert rps_violations(poses, controls, **{**RPS, "robot_diameter": d})[
        "collision_violations"] == 1
    one, u = _still(4, [(0.0, 0.0)])
    assert rps_violations(one, u, **RPS)["collision_violations"] == 0


def test_wheel_speed_just_above_and_below_the_limit():
    r, base, limit = RPS["wheel_radius"], RPS["base_length"], RPS["wheel_speed_limit"]
    poses, controls = _still(6, [(0.0, 0.0), (0.5, 0.0)])
    # iteration 0: straight at rps's top speed 0.2 m/s, wheels at exactly the limit: allowed
    controls[0, 0] = (0.2, 0.0)
    # iteration 1: the right wheel just above, (2 v + l w) / (2 r) = limit (1 + 1e-9)
    w = 2.0
    controls[1, 1] = (limit * (1 + 1e-9) * r - base * w / 2, w)
    # iteration 2: just below
    controls[2, 1] = (limit * (1 - 1e-9) * r - base * w / 2, w)
    # iteration 3: turning on the spot, the left wheel backwards above the limit
    controls[3, 0] = (0.0, 2.0 * r * limit / base * (1 + 1e-6))
    controls[5] = 100.0  # the last row is applied at no iteration
    out = rps_violations(poses, controls, **RPS)
    assert out["actuator_violations"] == 2
    assert rps_violations(poses, controls, **{**RPS, "wheel_speed_limit": math.inf})[
        "actuator_violations"] == 0
    # controls without the final row give the same counts
    assert rps_violations(poses, controls[:-1], **RPS) == out


def test_degenerate_and_bad_shapes():
    poses, controls = _still(1, [(5.0, 5.0), (5.0, 5.0)])
    assert rps_violations(poses, controls, **RPS) == dict.fromkeys(VIOLATION_METRICS, 0)
    with pytest.raises(ValueError, match="poses"):
        rps_violations(np.zeros((3, 2)), np.zeros((3, 2, 2)), **RPS)
    with pytest.raises(ValueError, match="controls"):
        rps_violations(np.zeros((3, 2, 3)), np.zeros((1, 2, 2)), **RPS)


def _arrays(poses, controls):
    t, m = poses.shape[:2]
    return {"rho": np.zeros((t, m)), "leader_s": np.zeros(t), "F_refs": np.zeros(t),
            "F_robots": np.zeros(t), "rewards": np.zeros((t, m)), "poses": poses,
            "controls": controls}


def test_episode_metrics_read_the_config_fields():
    from formation_envs import scenarios
    from formation_envs.config import with_overrides

    cfg = scenarios.get("triangle")
    poses, controls = _still(4, [(0.0, 0.0), (0.05, 0.0), (3.0, 0.0)])
    controls[:, 0] = (10.0, 0.0)
    met = episode_metrics(_arrays(poses, controls), cfg, None)
    # no arena, no wheel limit on the paper-scale configs; diameter 2 * robot_radius = 0.1
    assert (met["boundary_violations"], met["collision_violations"],
            met["actuator_violations"]) == (0, 3, 0)
    walled = with_overrides(cfg, arena=(-2.0, 2.0, -2.0, 2.0), wheel_speed_limit=12.5,
                            robot_radius=0.01)
    poses[..., 0] -= 1.5  # robot 2 at x = 1.5 stays inside; move everyone left
    poses[:, 0, 0] = -3.0  # robot 0 outside every iteration
    met = episode_metrics(_arrays(poses, controls), walled, None)
    assert (met["boundary_violations"], met["collision_violations"],
            met["actuator_violations"]) == (3, 0, 3)


def test_old_result_files_read_the_new_metrics_as_null(tmp_path):
    from baselines.evaluate import format_table
    from baselines.results import load_result
    from baselines.tables import columns_csv, columns_markdown, group_column, policy_column

    old = os.path.join(ROOT, "results", "triangle", "ppo_plain_s0", "evaluation", "model.json")
    with open(old, encoding="utf-8") as fh:
        raw = json.load(fh)
    assert not set(VIOLATION_METRICS) & set(raw["aggregate"])  # committed before the metrics
    res = load_result(old)
    for name in VIOLATION_METRICS:
        assert res["aggregate"][name]["n"] == 0 and res["aggregate"][name]["mean"] is None
        assert all(ep[name] is None for ep in res["per_episode"])
    text = format_table(res)
    assert "boundary_violations" in text
    col = policy_column(res, "old")
    assert col.cell("actuator_violations") == "n/a"
    assert "| collision_violations [count] ↓ | n/a |" in columns_markdown([col])
    assert "boundary_violations," in columns_csv([col])
    group = group_column([res, load_result(old)], "g")
    assert group.cell("boundary_violations") == "n/a"
    # format_table of a document whose aggregate lacks them (not through load_result)
    assert "n/a" in format_table({"aggregate": {k: v for k, v in res["aggregate"].items()
                                                if k not in VIOLATION_METRICS}})
    with open(old, encoding="utf-8") as fh:
        assert json.load(fh) == raw  # reading changed nothing on disk
