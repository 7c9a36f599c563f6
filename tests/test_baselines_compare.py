"""python -m baselines.compare: side-by-side tables (Markdown, CSV), CI bars, learning curves
and trajectory overlays, from result files, run directories or policies run on the spot."""

from __future__ import annotations

import csv
import json

import pytest

from baselines import compare, evaluate

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def results(tmp_path):
    files = []
    for policy in ("random", "expert"):
        path = tmp_path / f"{policy}.json"
        assert evaluate.main(["--policy", policy, "--episodes", "3", "--set", "max_cycles=60",
                              "--quiet", "--out", str(path)]) == 0
        files.append(str(path))
    return files


def test_tables_and_plots_from_result_files(tmp_path, results, capsys):
    out = tmp_path / "cmp"
    assert compare.main([*results, "--out-dir", str(out)]) == 0
    md = (out / "comparison.md").read_text()
    header = next(line for line in md.splitlines() if line.startswith("| metric"))
    assert header == "| metric | expert | random |"  # the expert is the reference column
    assert "| mean_tracking_error | " in md and " ± " in md
    with open(out / "comparison.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:6] == ["metric", "expert_mean", "expert_std", "expert_ci95_low",
                           "expert_ci95_high", "expert_n"]
    assert [r[0] for r in rows[1:4]] == ["return", "mean_tracking_error", "tail_tracking_error"]
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["kind"] == "comparison" and doc["same_seeds"] and doc["reference"] == "expert"
    assert doc["ratio_to_reference"]["mean_tracking_error"]["random"] > 3
    for name in ("metrics.png", "overlay.png"):
        assert (out / name).read_bytes()[:8] == PNG
    assert not (out / "learning_curves.png").exists()  # no run directories given
    assert "wrote" in capsys.readouterr().out


def test_run_policies_first_and_learning_curves_from_run_dirs(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines import train

    run = tmp_path / "ppo"
    assert train.main(["--algo", "ppo", "--hp", "n_steps=32", "--hp", "batch_size=48",
                       "--n-envs", "1", "--timesteps", "192", "--set", "max_cycles=10",
                       "--eval-episodes", "2", "-o", "log.every=16", "--run-dir", str(run),
                       "--no-progress"]) == 0
    out = tmp_path / "cmp"
    assert compare.main([str(run), "--run", "random", "--episodes", "2", "--set",
                         "max_cycles=10", "--seed", "1000", "--out-dir", str(out),
                         "--labels", "expert,ppo,random"]) == 0
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["labels"] == ["expert", "ppo", "random"] and doc["same_seeds"]
    assert (out / "results" / "random.json").is_file()
    for name in ("metrics.png", "overlay.png", "learning_curves.png"):
        assert (out / name).read_bytes()[:8] == PNG


@pytest.mark.parametrize("argv,message", [
    ([], "error: input: nothing to compare"),
    (["missing.json"], "error: result: no such file"),
    (["BAD"], "error: result: cannot read"),
    (["RES", "--metrics", "speed"], "error: --metrics: unknown metric 'speed'"),
    (["RES", "--labels", "a,b,c"], "error: --labels: 3 labels for 1 results"),
    (["--run", "expert", "--scenario", "nope"], "error: scenario: unknown name"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, results, argv, message):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    argv = [str(bad) if a == "BAD" else results[0] if a == "RES" else a for a in argv]
    assert compare.main([*argv, "--out-dir", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message), err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_schema_version_is_checked(tmp_path, results, capsys):
    with open(results[0]) as fh:
        data = json.load(fh)
    data["schema_version"] = 99
    path = tmp_path / "future.json"
    path.write_text(json.dumps(data))
    assert compare.main([str(path), "--no-plots", "--out-dir", str(tmp_path / "o")]) == 2
    assert "schema_version 99 is not supported" in capsys.readouterr().err
