"""python -m baselines.compare: every column on the same episodes (scenario, split, seeds,
overrides), run directories re-evaluated, result files of other episodes refused, groups of
training runs as one column (IQM over their pooled episodes), tables, JSON and plots."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
from scipy.stats import trim_mean

from baselines import compare, evaluate
from baselines.tables import fmt

PNG = b"\x89PNG\r\n\x1a\n"
TINY = ["--episodes", "2", "--set", "max_cycles=20"]


def _one_line_error(capsys, start):
    err = capsys.readouterr().err
    assert err.startswith(start), err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def _result(tmp_path, policy, *args):
    path = tmp_path / f"{policy}_{'_'.join(args).replace('=', '')}.json"
    assert evaluate.main(["--policy", policy, "--quiet", "--out", str(path), *args]) == 0
    return str(path)


def _per_episode(path, name):
    with open(path) as fh:
        return [ep[name] for ep in json.load(fh)["per_episode"]]


def test_policies_on_the_test_split_same_seeds_tables_and_plots(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert compare.main(["--run", "expert", "--run", "random", "--split", "test", *TINY,
                         "--out-dir", str(out)]) == 0
    md = (out / "comparison.md").read_text()
    head = md.split("| metric")[0]
    assert "split `test`" in head and "2 episodes per policy" in head
    assert "seeds 1000-1001" in head and "deterministic actions" in head
    assert "max_cycles=20" in head and "percentile bootstrap" in head
    header = next(line for line in md.splitlines() if line.startswith("| metric"))
    assert header == "| metric | expert | random |"  # the given expert is the one reference
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["split"] == "test" and doc["seeds"] == [1000, 1001] and doc["same_seeds"]
    assert doc["ratio_to_reference"]["mean_tracking_error"]["random"] > 1
    for col in doc["columns"]:
        assert col["kind"] == "policy" and col["split"] == "test"
        assert col["seeds"] == [1000, 1001] and col["scenario"] == "triangle"
        # the interval is made of the episodes' values (read back from the saved results)
        values = _per_episode(col["files"][0], "mean_tracking_error")
        m = col["metrics"]["mean_tracking_error"]
        assert min(values) <= m["ci95_low"] <= m["mean"] <= m["ci95_high"] <= max(values)
        assert m["mean"] == pytest.approx(np.mean(values), rel=1e-12)
        with open(col["files"][0]) as fh:
            assert json.load(fh)["split"] == "test"
    assert sorted(os.listdir(out / "results")) == ["expert.json", "random.json"]
    with open(out / "comparison.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:6] == ["metric", "expert_mean", "expert_std", "expert_ci95_low",
                           "expert_ci95_high", "expert_n"]
    for name in ("metrics.png", "overlay.png"):
        assert (out / name).read_bytes()[:8] == PNG
    assert not (out / "learning_curves.png").exists()  # no training runs
    assert "wrote" in capsys.readouterr().out


def test_matching_result_files_are_used_and_others_refused(tmp_path, capsys):
    same = _result(tmp_path, "expert", "--seed", "1000", *TINY)
    out = tmp_path / "cmp"
    assert compare.main([same, "--run", "random", *TINY, "--out-dir", str(out),
                         "--no-plots"]) == 0
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["labels"] == ["expert", "random"] and doc["files"][0] == same
    assert sorted(os.listdir(out / "results")) == ["random.json"]  # the expert was given
    for args, field in ((["--seed", "0", *TINY], "seeds"),
                        (["--seed", "1000", "--split", "test", *TINY], "split"),
                        (["--seed", "1000", "--episodes", "2"], "overrides")):
        other = _result(tmp_path, "expert", *args)
        capsys.readouterr()
        assert compare.main([other, "--run", "random", *TINY, "--out-dir", str(out),
                             "--no-plots"]) == 2
        err = _one_line_error(capsys, "error: input: ")
        assert f"({field} differ)" in err and "pass the run directory instead" in err


def test_number_format():
    # 4 significant digits; scientific notation only for very small or large values
    assert [fmt(v) for v in (0.05142, 349.0, 0.0, 1.0, 12345.6, 3.2e-18, 5.12e-4, None)] == [
        "0.05142", "349", "0", "1", "12346", "3.2e-18", "5.12e-4", "n/a"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Two tiny PPO runs (seeds 0 and 1); run 0 also evaluated by train on its own seeds."""
    pytest.importorskip("stable_baselines3")
    from baselines import train

    root = tmp_path_factory.mktemp("runs")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TMPDIR", str(root))  # SB3 writes SB3-* folders there
        for seed, evals in ((0, "2"), (1, "0")):
            assert train.main(["--algo", "ppo", "--hp", "n_steps=32", "--hp", "batch_size=48",
                               "--n-envs", "1", "--timesteps", "64", "--set", "max_cycles=20",
                               "--eval-episodes", evals, "--seed", str(seed), "-o",
                               "log.every=16", "--run-dir", str(root / f"ppo_s{seed}"),
                               "--no-progress"]) == 0
    return root


def test_run_directory_is_re_evaluated_on_the_comparison_seeds(trained, tmp_path):
    run = trained / "ppo_s0"
    own = json.loads((run / "evaluation" / "model.json").read_text())["seeds"]
    out = tmp_path / "cmp"
    assert compare.main([str(run), "--run", "random", "--seed", "7", *TINY,
                         "--out-dir", str(out), "--labels", "expert,ppo,random"]) == 0
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["labels"] == ["expert", "ppo", "random"] and doc["same_seeds"]
    assert own != [7, 8] and all(c["seeds"] == [7, 8] for c in doc["columns"])
    assert doc["columns"][1]["members"] == [str(run)]
    for name in ("metrics.png", "overlay.png", "learning_curves.png"):
        assert (out / name).read_bytes()[:8] == PNG


def test_group_of_runs_is_one_column(trained, tmp_path):
    runs = [str(trained / "ppo_s0"), str(trained / "ppo_s1")]
    out = tmp_path / "cmp"
    assert compare.main(["--group", f"ppo={trained}/ppo_s*", "--group", f"pair={','.join(runs)}",
                         "--run", runs[0], *TINY, "--out-dir", str(out)]) == 0
    # each run evaluated once, however many columns it is in
    assert sorted(os.listdir(out / "results")) == ["expert.json", "ppo_ppo_s0.json",
                                                    "ppo_ppo_s1.json"]
    doc = json.loads((out / "comparison.json").read_text())
    assert doc["labels"] == ["expert", "ppo", "pair", "ppo:ppo_s0"]  # in command-line order
    group = doc["columns"][1]
    assert group["kind"] == "group" and group["members"] == runs
    assert group["seeds"] == [1000, 1001] and group["split"] == "train"
    values = np.array([_per_episode(f, "mean_tracking_error") for f in group["files"]])
    m = group["metrics"]["mean_tracking_error"]
    assert m["n_runs"] == 2 and m["n"] == 4
    np.testing.assert_allclose(m["run_means"], values.mean(axis=1), rtol=1e-12)
    assert m["std"] == pytest.approx(values.mean(axis=1).std(ddof=1), rel=1e-12)
    assert m["iqm"] == pytest.approx(trim_mean(values.ravel(), 0.25), rel=1e-12)
    assert values.min() <= m["iqm_ci95_low"] <= m["iqm"] <= m["iqm_ci95_high"] <= values.max()
    assert doc["columns"][2]["metrics"] == group["metrics"]  # the same runs, listed by hand
    assert doc["columns"][3]["metrics"]["mean_tracking_error"]["mean"] == m["run_means"][0]
    md = (out / "comparison.md").read_text()
    assert "| ppo (2 runs) |" in md and "over 2 runs)" in md
    for name in ("metrics.png", "overlay.png", "learning_curves.png"):
        assert (out / name).read_bytes()[:8] == PNG


@pytest.mark.parametrize("argv,message", [
    ([], "error: input: nothing to compare"),
    (["missing.json"], "error: result: no such file"),
    (["BAD"], "error: result: cannot read"),
    (["--run", "random", "--metrics", "speed"], "error: --metrics: unknown metric 'speed'"),
    (["--run", "random", "--labels", "a,b,c"], "error: --labels: 3 labels for 2 columns"),
    (["--run", "expert", "--scenario", "nope"], "error: scenario: unknown name"),
    (["--group", "g=NOWHERE/run_s*"], "error: --group g: pattern"),
    (["--group", "g"], "error: --group: expected LABEL=DIR"),
    (["--split", "val", "--run", "expert"], "error: argument --split: invalid choice"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    argv = [str(bad) if a == "BAD" else a.replace("NOWHERE", str(tmp_path)) for a in argv]
    assert compare.main([*argv, *TINY, "--out-dir", str(tmp_path / "o"), "--no-plots"]) == 2
    _one_line_error(capsys, message)


def test_schema_version_is_checked(tmp_path, capsys):
    path = _result(tmp_path, "random", "--seed", "1000", *TINY)
    with open(path) as fh:
        data = json.load(fh)
    data["schema_version"] = 99
    future = tmp_path / "future.json"
    future.write_text(json.dumps(data))
    assert compare.main([str(future), "--no-plots", "--out-dir", str(tmp_path / "o")]) == 2
    assert "schema_version 99 is not supported" in capsys.readouterr().err


def test_overlay_of_a_procedural_episode_draws_its_own_task(tmp_path):
    """The procedural scenario draws a task per episode: the overlay shows episode k's own
    obstacles and path (a batch of drawn obstacles is not one list of circles)."""
    pytest.importorskip("matplotlib")
    from baselines.figures import plot_overlay
    from baselines.rollout import run_episodes
    from formation_envs import ExpertPolicy, scenarios

    cfg = scenarios.get("procedural", max_cycles=30)
    ro = run_episodes(cfg, ExpertPolicy(cfg), 3, seed=5)
    task = ro.trajectory(1).config
    assert task.path is not cfg.path  # the drawn task, not the template
    out = plot_overlay({"expert": ro}, tmp_path / "overlay.png", k=1)
    assert os.path.getsize(out) > 0
