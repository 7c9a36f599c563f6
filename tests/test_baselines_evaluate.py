"""python -m baselines.evaluate: the expert's numbers, a stable JSON schema, trajectory files
with simulate()'s arrays, figures, and one-line errors for bad input."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from baselines import evaluate
from baselines.results import load_result
from formation_envs import simulate
from formation_envs.metrics import METRICS, paper_metrics
from formation_envs.rollout import TRAJECTORY_ARRAYS

#: The schema of result files, spelled out: changing it must be deliberate (schema_version).
TOP_KEYS = {"schema_version", "kind", "created", "scenario", "split", "overrides", "policy", "episodes",
            "seed", "seeds", "deterministic", "scenario_info", "versions", "metrics_doc",
            "per_episode", "aggregate"}
EPISODE_KEYS = {"seed", "return", "mean_tracking_error", "tail_tracking_error",
                "final_reference_formation_error", "mean_robot_formation_error",
                "path_progress", "time_to_finish", "obstacle_collisions",
                "min_obstacle_clearance", "min_robot_separation", "control_effort", "steps",
                "boundary_violations", "collision_violations", "actuator_violations"}
AGG_KEYS = {"n", "mean", "std", "ci95_low", "ci95_high", "ci95_halfwidth"}
POLICY_KEYS = {"spec", "kind", "label", "algo", "model_path", "vecnormalize_path", "run_dir"}


def _no_nan(text: str) -> None:
    for token in ("NaN", "Infinity"):
        assert token not in text


def test_expert_on_triangle_reproduces_the_core_numbers(tmp_path, capsys):
    out = tmp_path / "expert.json"
    assert evaluate.main(["--scenario", "triangle", "--policy", "expert", "--episodes", "3",
                          "--seed", "0", "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "mean_tracking_error" in table and "95% CI" in table
    text = out.read_text()
    _no_nan(text)
    res = json.loads(text)
    for k, ep in enumerate(res["per_episode"]):
        ref = paper_metrics(simulate("triangle", seed=k))
        assert ep["seed"] == k
        assert ep["steps"] == ref["steps"]
        assert ep["time_to_finish"] == pytest.approx(ref["time_to_finish_s"], abs=1e-12)
        assert ep["tail_tracking_error"] == pytest.approx(ref["tail_max_rho_m"], rel=1e-12)
        assert ep["final_reference_formation_error"] == pytest.approx(ref["final_F_refs"],
                                                                      abs=1e-15)
    first = res["per_episode"][0]
    assert (first["steps"], first["time_to_finish"]) == (349, pytest.approx(17.45))
    assert first["tail_tracking_error"] == pytest.approx(0.05142, rel=1e-3)
    assert res["aggregate"]["path_progress"]["mean"] == 1.0


def test_result_schema_is_stable(tmp_path):
    out = tmp_path / "r.json"
    assert evaluate.main(["--scenario", "FormationEnvs/TriangleObstacle-v1", "--policy", "random",
                          "--episodes", "2", "--seed", "4", "--set", "max_cycles=30",
                          "--set", "gains.gamma=4", "--quiet", "--out", str(out)]) == 0
    text = out.read_text()
    _no_nan(text)
    res = json.loads(text)
    assert set(res) == TOP_KEYS
    assert res["schema_version"] == 1 and res["kind"] == "evaluation"
    assert res["scenario"] == "triangle_obstacle" and res["seeds"] == [4, 5]
    assert res["split"] == "train"
    assert res["overrides"] == {"max_cycles": 30, "gains": {"gamma": 4}}
    assert set(res["policy"]) == POLICY_KEYS and res["policy"]["kind"] == "random"
    assert set(res["metrics_doc"]) == set(METRICS) == EPISODE_KEYS - {"seed"}
    assert all(set(ep) == EPISODE_KEYS for ep in res["per_episode"])
    assert set(res["aggregate"]) == set(METRICS) | {"finish_rate", "contact_share"}
    assert all(set(a) == AGG_KEYS for a in res["aggregate"].values())
    # undefined values are null, not NaN
    assert all(ep["time_to_finish"] is None for ep in res["per_episode"])
    assert res["aggregate"]["time_to_finish"]["mean"] is None
    assert load_result(out) == res


def test_nulls_for_single_robot_free_metrics(tmp_path):
    out = tmp_path / "one.json"
    assert evaluate.main(["--episodes", "1", "--set", "max_cycles=20", "--quiet",
                          "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    agg = res["aggregate"]["mean_tracking_error"]
    assert agg["n"] == 1 and agg["std"] is None and agg["ci95_low"] is None
    assert res["per_episode"][0]["min_obstacle_clearance"] is None


def test_saved_trajectories_equal_simulate(tmp_path):
    path = tmp_path / "traj.npz"
    assert evaluate.main(["--scenario", "triangle_obstacle", "--episodes", "3", "--seed", "5",
                          "--quiet", "--save-trajectories", str(path)]) == 0
    with np.load(path) as data:
        lengths = data["lengths"]
        for k in range(3):
            ref = simulate("triangle_obstacle", seed=5 + k)
            assert lengths[k] == len(ref)
            for name in TRAJECTORY_ARRAYS:
                np.testing.assert_allclose(data[name][k, :lengths[k]], getattr(ref, name),
                                           rtol=1e-12, atol=1e-12, err_msg=name)
            assert np.isnan(data["poses"][k, lengths[k]:]).all()
        assert str(data["scenario"]) == "triangle_obstacle"


def test_plot_and_video(tmp_path, capsys):
    png, gif = tmp_path / "fig" / "expert.png", tmp_path / "v.gif"
    assert evaluate.main(["--episodes", "1", "--set", "max_cycles=40", "--plot", str(png),
                          "--video", str(gif)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    assert f"wrote {png}" in capsys.readouterr().out
    assert sorted(os.listdir(tmp_path / "fig")) == ["expert.png"]  # no temporary left over


@pytest.mark.parametrize("argv,message", [
    (["--scenario", "nope"], "error: scenario: unknown name 'nope'"),
    (["--set", "gains.foo=1"], "error: gains.foo: unknown configuration key"),
    (["--set", "dt=abc"], "error: dt: expected a real number"),
    (["--set", "dt"], "error: --set: expected key=value"),
    (["--episodes", "abc"], "error: argument --episodes: expected an integer >= 1, got 'abc'"),
    (["--seed", "-3"], "error: argument --seed"),
    (["--policy", "missing/model.zip"], "error: model: no such file"),
    (["--policy", "CORRUPT", "--algo", "ppo"], "error: model: cannot load"),
    (["--policy", "CORRUPT"], "error: model: cannot tell the algorithm"),
    (["--policy", "CORRUPT", "--algo", "dqn"], "error: algo: unknown algorithm 'dqn'"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"not a zip file")
    argv = [str(corrupt) if a == "CORRUPT" else a for a in argv]
    assert evaluate.main([*argv, "--episodes", "1"] if "--episodes" not in argv else argv) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(message)
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err


def test_cli_subprocess_exit_codes(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    bad = subprocess.run([sys.executable, "-m", "baselines.evaluate", "--set", "nokey=1"],
                         capture_output=True, text=True, env=env, cwd=tmp_path)
    assert bad.returncode == 2
    assert bad.stderr.startswith("error: nokey: unknown configuration key")
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
    good = subprocess.run([sys.executable, "-m", "baselines.evaluate", "--episodes", "2",
                           "--set", "max_cycles=10", "--out", "r.json"],
                          capture_output=True, text=True, env=env, cwd=tmp_path)
    assert good.returncode == 0, good.stderr
    assert "mean_tracking_error" in good.stdout
    assert math.isfinite(json.loads((tmp_path / "r.json").read_text())["aggregate"]["return"]
                         ["mean"])
