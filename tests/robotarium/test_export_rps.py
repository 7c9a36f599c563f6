"""``--format robotarium``: the exported standalone scripts run under ``rps`` to the end with
no errors reported, reach the formation, and follow the package's own trajectory.

Each case exports a script with ``python -m baselines.export --format robotarium``, runs
it in a subprocess (``MPLBACKEND=Agg``, ``--no-figure --trajectory``) and compares the
robots' positions with :func:`formation_envs.rollout.simulate` of the same config with
the start noise off (the script starts at the preset's nominal poses).

The two differ only in the plant: ``rps`` integrates the unicycle with forward Euler at
0.033 s, the package follows exact arcs (with an exact-arc plant the script reproduces
the package's expert trajectory to 4e-16 m; tests/test_export_cli.py). Measured
(2026-12, rps 1.0, numpy 2.4) maximum distance between a robot's position under rps
and in the package over the whole episode: triangle 2.2 mm, triangle_obstacle 6.1 mm,
line_sine 2.9 mm (the other preset scenarios: 0.6 to 8.5 mm, square_figure_eight the
largest over its 4940 iterations); the bounds below are about twice that. A learned
residual PPO policy of triangle (an intermediate checkpoint of
results/robotarium/triangle_residual_s0) measured 6.3 mm: its turn rate reacts hard
enough that float32 rounding alone, with an exact-arc plant, moves it by 0.4 mm; its
bound is 2 cm. With ``safety=barrier`` (rps's certificate in the script, the package's
exact QP in ours) line_sine measured 2.7 mm; bound 1 cm.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rps")
pytest.importorskip("cvxopt")

from baselines import export
from baselines.robotarium_export import drawn_task
from formation_envs import scenarios
from formation_envs.config import with_overrides
from formation_envs.rollout import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RUN = os.path.join(ROOT, "results", "robotarium", "triangle_residual_s0")
NO_ERRORS = "No errors in your simulation!"
#: scenario -> (max position difference rps vs package [m], tail tracking error bound [m])
EXPERT_CASES = {
    "triangle": (0.005, 0.03),
    "triangle_obstacle": (0.012, 0.05),
    "line_sine": (0.006, 0.03),
}
#: The same with the barrier on (the preset's default): scenario -> (bound, tail bound).
BARRIER_CASES = {
    "triangle": (0.02, 0.06),
    "triangle_obstacle": (0.02, 0.08),
    "line_sine": (0.02, 0.06),
}
#: procedural under the preset, barrier on: (split, --task-seed) -> (bound, tail bound).
#: Measured: train split, task seeds 0-16, 0.8 to 4.4 mm (seed 11 the largest), tail 0.009 to
#: 0.013 m; test split (curvature up to 1.5 1/m), seeds 0-7, 1.0 to 2.4 cm
#: (seed 0 the largest; 2.3 cm with safety=none too: the plant, not the barrier). Seed 5 of
#: the train split starts with a heading past pi (the export wraps it).
PROCEDURAL_CASES = {("train", 5): (0.01, 0.03), ("train", 11): (0.01, 0.03),
                    ("test", 0): (0.05, 0.03)}
LEARNED_BOUND = 0.02
#: Final F(x - p0) of the robots: at the formation (the barrier leaves more: triangle_obstacle
#: measured 0.013, its robots still within 5 cm of their references over the second half).
F_FINAL, F_FINAL_BARRIER = 1e-3, 2e-2


def _run_script(script: str, tmp_path, *extra: str) -> tuple[str, dict[str, np.ndarray]]:
    out = tmp_path / "trajectory.npz"
    proc = subprocess.run([sys.executable, script, "--no-figure", "--trajectory", str(out),
                           *extra],
                          cwd=tmp_path, capture_output=True, text=True, timeout=600,
                          check=False, env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with np.load(out) as z:
        arrays = {k: z[k] for k in z.files}
    return proc.stdout, arrays


def _export(args: list[str], tmp_path) -> str:
    script = str(tmp_path / "experiment.py")
    assert export.main([*args, "--format", "robotarium", "--out", script, "--quiet"]) == 0
    return script


def _check(stdout: str, got: dict[str, np.ndarray], config, policy, bound: float,
           tail_bound: float, f_final: float = 1e-3) -> float:
    assert NO_ERRORS in stdout, stdout
    # the leader finished, the robots are at the formation
    assert got["leader_s"][-1] >= config.path.length
    tail = float(got["rho"][len(got["rho"]) // 2:].max())
    assert tail < tail_bound, tail
    assert got["F_robots"][-1] < f_final
    ours = simulate(with_overrides(config, init_position_noise=0.0, init_heading_noise=0.0),
                    policy, seed=0)
    np.testing.assert_allclose(got["poses"][0], ours.poses[0], atol=1e-12)
    assert abs(len(got["poses"]) - len(ours.poses)) <= 10
    t = min(len(got["poses"]), len(ours.poses))
    diff = float(np.linalg.norm(got["poses"][:t, :, :2] - ours.poses[:t, :, :2], axis=-1).max())
    assert diff < bound, diff
    assert abs(tail - float(ours.rho[len(ours.rho) // 2:].max())) < bound
    return diff


@pytest.mark.parametrize("scenario", sorted(EXPERT_CASES))
def test_expert_script_runs_under_rps_and_matches(scenario, tmp_path):
    """Without the barrier (safety=none): the plant is the only difference."""
    script = _export(["--policy", "expert", "--scenario", scenario, "--set", "safety=none"],
                     tmp_path)
    stdout, got = _run_script(script, tmp_path)
    config = scenarios.get(scenario, preset="robotarium", safety="none")
    bound, tail_bound = EXPERT_CASES[scenario]
    _check(stdout, got, config, "expert", bound, tail_bound)


@pytest.mark.parametrize("scenario", sorted(BARRIER_CASES))
def test_expert_script_with_rps_barrier(scenario, tmp_path):
    """The preset's default, safety=barrier: rps's own certificate inside the script (cvxopt
    at rps's 1e-2 tolerances), the package's exact QP in ours; no violation, at the
    formation, and the package's trajectory within the bound."""
    script = _export(["--policy", "expert", "--scenario", scenario], tmp_path)
    with open(script, encoding="utf-8") as fh:
        assert "BARRIER = True" in fh.read()
    stdout, got = _run_script(script, tmp_path)
    config = scenarios.get(scenario, preset="robotarium")
    assert config.safety == "barrier"
    bound, tail_bound = BARRIER_CASES[scenario]
    _check(stdout, got, config, "expert", bound, tail_bound, f_final=F_FINAL_BARRIER)


@pytest.mark.parametrize(("split", "task_seed"), sorted(PROCEDURAL_CASES))
def test_procedural_task_script_under_rps(split, task_seed, tmp_path):
    """procedural's preset: the task a seed draws (the refitted generator, inside the arena)
    exported with --task-seed, rps's barrier in the script; no error reported, at the
    formation, and the package's trajectory on the same drawn task within the bound."""
    script = _export(["--policy", "expert", "--scenario", "procedural", "--set",
                      f"split={split}", "--task-seed", str(task_seed)], tmp_path)
    stdout, got = _run_script(script, tmp_path)
    config = drawn_task(scenarios.get("procedural", preset="robotarium", split=split),
                        task_seed)
    bound, tail_bound = PROCEDURAL_CASES[split, task_seed]
    _check(stdout, got, config, "expert", bound, tail_bound, f_final=F_FINAL_BARRIER)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_expert_script_from_rps_random_starts(seed, tmp_path):
    """Starts the task did not choose: rps's generate_initial_conditions (--random-start).
    With the barrier (the preset's default) every run ends with no error reported, the
    leader at its path's end and the robots at the formation."""
    script = _export(["--policy", "expert", "--scenario", "triangle"], tmp_path)
    stdout, got = _run_script(script, tmp_path, "--random-start", str(seed))
    assert NO_ERRORS in stdout, stdout
    config = scenarios.get("triangle", preset="robotarium")
    assert got["leader_s"][-1] >= config.path.length
    # at the formation: the references' F descends to 0 (Theorem II.1), and over the second
    # half every robot stays within 6 cm of its reference (measured: 1.3 to 3.7 cm)
    assert float(got["rho"][len(got["rho"]) // 2:].max()) < 0.06
    assert not np.allclose(got["poses"][0], np.asarray(config.initial_poses))


@pytest.mark.skipif(not os.path.isfile(os.path.join(RUN, "model.zip")),
                    reason="no committed learned run with preset=robotarium yet")
def test_learned_script_runs_under_rps_and_matches(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.policies import load_actor, policy_config
    from baselines.runs import read_run_file

    script = _export(["--policy", RUN], tmp_path)
    stdout, got = _run_script(script, tmp_path)
    run = read_run_file(RUN)
    config = scenarios.get(run["scenario"], **run["overrides"])
    actor, info = load_actor(RUN, config)
    _check(stdout, got, policy_config(config, info), actor, LEARNED_BOUND, 0.05,
           f_final=F_FINAL_BARRIER)
