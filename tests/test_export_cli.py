"""``python -m baselines.export``'s command line without onnx or rps: help, clear errors for a
bad --format, a named policy and a missing onnx; the ``--format robotarium`` script of the
expert (what it imports, how it ends, and, run against a stand-in for ``rps`` that moves the
robots on exact arcs, the package's own trajectory)."""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
import types

import numpy as np
import pytest

from baselines import export
from baselines.robotarium_export import drawn_task
from formation_envs import scenarios
from formation_envs.config import with_overrides
from formation_envs.dynamics import unicycle_step
from formation_envs.rollout import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = os.path.join(ROOT, "results", "triangle", "ppo_plain_s0")


def test_help_works():
    proc = subprocess.run([sys.executable, "-m", "baselines.export", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False,
                          env={**os.environ, "PYTHONPATH": ROOT})
    assert proc.returncode == 0, proc.stderr
    assert "--format {onnx,robotarium}" in proc.stdout and "--policy" in proc.stdout


def test_bad_format_is_a_one_line_error(tmp_path, capsys):
    code = export.main(["--policy", RUN, "--format", "tflite", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: argument --format: invalid choice: 'tflite'")
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("policy, message", [
    ("expert", "the expert is not a network; use --format robotarium"),
    ("random", "'random' is not a network"),
])
def test_named_policies_are_refused(tmp_path, capsys, policy, message):
    out = tmp_path / "p.onnx"
    assert export.main(["--policy", policy, "--scenario", "triangle", "--out", str(out)]) == 2
    assert message in capsys.readouterr().err and not out.exists()
    with pytest.raises(ValueError, match="the expert is not a network"):
        export.export_onnx("expert", None, out)


def test_missing_policy_file(tmp_path, capsys):
    code = export.main(["--policy", str(tmp_path / "nothing"), "--out", str(tmp_path / "p")])
    assert code == 2 and "no such file" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("onnx") is not None, reason="onnx is installed")
def test_without_onnx_the_error_names_the_extra(tmp_path, capsys):
    out = tmp_path / "p.onnx"
    assert export.main(["--policy", RUN, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "pip install 'formation-envs[robotarium]'" in err and not out.exists()


# -- --format robotarium (no rps needed) ---------------------------------------------------

ALLOWED_IMPORTS = {"argparse", "math", "sys", "numpy", "rps"}


def _export_expert(tmp_path, scenario="triangle_obstacle", *extra):
    out = tmp_path / "experiment.py"
    assert export.main(["--policy", "expert", "--scenario", scenario, "--format", "robotarium",
                        "--out", str(out), "--quiet", *extra]) == 0
    return out


def test_robotarium_script_is_standalone(tmp_path):
    text = _export_expert(tmp_path).read_text(encoding="utf-8")
    compile(text, "experiment.py", "exec")
    tree = ast.parse(text)
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module.split(".")[0])
    assert imported <= ALLOWED_IMPORTS and {"numpy", "rps"} <= imported, imported
    main = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main")
    calls = [n.value for n in main.body if isinstance(n, ast.Expr)]
    assert isinstance(calls[-1], ast.Call) and calls[-1].func.attr == "call_at_scripts_end"
    assert "show_figure=not args.no_figure" in text and "initial_conditions=" in text


class _ExactArcs:
    """A stand-in for rps's Robotarium that moves the robots on exact arcs."""

    def __init__(self, number_of_robots, show_figure, sim_in_real_time, initial_conditions):
        assert initial_conditions.shape == (3, number_of_robots)
        self.poses = np.array(initial_conditions, dtype=np.float64)

    def get_poses(self):
        return self.poses

    def set_velocities(self, ids, velocities):
        self.velocities = np.array(velocities)

    def step(self):
        self.poses = unicycle_step(self.poses.T, self.velocities.T, 0.033).T.copy()

    def call_at_scripts_end(self):
        print("No errors in your simulation! (stand-in)")


def _load_on_exact_arcs(path, monkeypatch) -> types.ModuleType:
    """The exported script ``path`` imported with :class:`_ExactArcs` in place of rps."""
    robotarium = types.ModuleType("rps.robotarium")
    robotarium.Robotarium = _ExactArcs
    monkeypatch.setitem(sys.modules, "rps", types.ModuleType("rps"))
    monkeypatch.setitem(sys.modules, "rps.robotarium", robotarium)
    spec = importlib.util.spec_from_file_location("exported_experiment", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("scenario", ["triangle_obstacle", "square_figure_eight", "procedural"])
def test_robotarium_script_reproduces_the_package_on_exact_arcs(tmp_path, monkeypatch, capsys,
                                                                 scenario):
    """With the plant the package uses, the script's coordination, observation and expert
    give the package's trajectory (measured: 4e-16 m; rigid and offset formations; for
    procedural, the task of seed 4 with its path as the exported spline)."""
    extra = ("--task-seed", "4") if scenario == "procedural" else ()
    path = _export_expert(tmp_path, scenario, "--set", "safety=none", *extra)  # no certificate
    module = _load_on_exact_arcs(path, monkeypatch)
    out = tmp_path / "trajectory.npz"
    assert module.main(["--no-figure", "--trajectory", str(out)]) == 0
    assert "No errors" in capsys.readouterr().out
    got = np.load(out)
    config = scenarios.get(scenario, preset="robotarium", safety="none")
    if scenario == "procedural":
        config = drawn_task(config, 4)
        assert config.procedural is None and "seed 4" in config.description
    config = with_overrides(config, init_position_noise=0.0, init_heading_noise=0.0)
    ours = simulate(config, "expert", seed=0)
    assert got["poses"].shape == ours.poses.shape
    np.testing.assert_allclose(got["poses"][..., :2], ours.poses[..., :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["leader_s"], ours.leader_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["controls"], ours.controls[:-1], rtol=0, atol=1e-7)


def test_robotarium_refusals(tmp_path, capsys):
    out = tmp_path / "experiment.py"
    # procedural draws its task: the seed is required there, refused elsewhere
    for args, message in ((["--scenario", "procedural"], "--task-seed: procedural draws"),
                          (["--scenario", "triangle", "--task-seed", "1"], "only procedural"),
                          (["--scenario", "procedural", "--task-seed", "1", "--format", "onnx"],
                           "only --format robotarium")):
        fmt = [] if "onnx" in args else ["--format", "robotarium"]
        assert export.main(["--policy", "expert", *args, *fmt, "--out", str(out)]) == 2
        assert message in capsys.readouterr().err and not out.exists()
    with pytest.raises(ValueError, match="preset=robotarium"):
        export.export_robotarium("expert", scenarios.get("triangle"), out)
    config = scenarios.get("triangle", preset="robotarium")
    with pytest.raises(ValueError, match="exports 'expert' or an SB3 PPO/A2C MlpPolicy run"):
        export.export_robotarium("random", config, out)
    # rps's certificate has no obstacle rows, no disturbance bound, and clamps at 0.2 m/s
    for barrier in ({"obstacles": True}, {"magnitude_limit": 0.15}, {"disturbance_bound": 0.01}):
        with pytest.raises(ValueError, match="^barrier: the script filters through rps"):
            export.export_robotarium("expert", scenarios.get(
                "triangle_obstacle", preset="robotarium", barrier=barrier), out)
    assert not out.exists()
    # a run trained without the preset
    assert export.main(["--policy", RUN, "--format", "robotarium", "--out", str(out)]) == 2
    assert "preset=robotarium" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("mode", ["increment", "lowpass"])
def test_robotarium_script_maps_actions_from_the_last_command(tmp_path, monkeypatch, capsys,
                                                              mode):
    """A (barely trained) network in the increment or lowpass mode, exported: on the exact-arc
    stand-in its script gives the package's trajectory under the same model, so the script
    reads the actions from the last command as formation_envs.actions does."""
    pytest.importorskip("stable_baselines3")
    from baselines import train
    from baselines.policies import load_actor, policy_config
    from baselines.runs import read_run_file

    run = tmp_path / "run"
    assert train.main(["--algo", "ppo", "--hp", "n_steps=32", "--hp", "batch_size=48",
                       "--n-envs", "1", "--timesteps", "64", "--run-dir", str(run),
                       "--scenario", "triangle", "--set", "preset=robotarium",
                       "--set", "init_position_noise=0.02", "--set", "init_heading_noise=0.5",
                       "--set", "safety=none", "--set", f"action_mode={mode}",
                       "--set", "residual_scale=0.5", "--eval-episodes", "0",
                       "--no-progress"]) == 0
    script = tmp_path / "experiment.py"
    assert export.main(["--policy", str(run), "--format", "robotarium", "--out", str(script),
                        "--quiet"]) == 0
    module = _load_on_exact_arcs(script, monkeypatch)
    out = tmp_path / "trajectory.npz"
    assert module.main(["--no-figure", "--trajectory", str(out), "--max-iterations", "60"]) == 0
    capsys.readouterr()
    got = np.load(out)
    saved = read_run_file(str(run))
    config = scenarios.get(saved["scenario"], **saved["overrides"])
    actor, info = load_actor(str(run), config)
    config = with_overrides(policy_config(config, info), init_position_noise=0.0,
                            init_heading_noise=0.0)
    assert config.action_mode == mode
    ours = simulate(config, actor, steps=len(got["poses"]) - 1, seed=0)
    np.testing.assert_allclose(got["poses"][..., :2], ours.poses[..., :2], rtol=0, atol=1e-5)
    np.testing.assert_allclose(got["controls"], ours.controls[:-1], rtol=0, atol=1e-5)
