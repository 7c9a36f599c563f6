"""python -m baselines.train: every algorithm on a tiny budget (save, load, evaluate), resume
continues the step count, checkpoints are atomic, output stays in the run directory."""

from __future__ import annotations

import json
import os

import pytest

pytest.importorskip("stable_baselines3")

from baselines import evaluate, sb3_train, train
from baselines.sb3_train import latest_checkpoint, list_checkpoints, save_checkpoint
from baselines.training_config import CONFIG_DIR, load_config

#: Per-algorithm overrides that make one update happen within 64 timesteps.
TINY = {
    "ppo": ["--hp", "n_steps=32", "--hp", "batch_size=48"],
    "ppo_caps": ["--hp", "n_steps=32", "--hp", "batch_size=48", "--hp", "caps_temporal=0.1",
                 "--hp", "caps_spatial=0.1"],
    "a2c": ["--hp", "n_steps=8"],
    "trpo": ["--hp", "n_steps=32", "--hp", "batch_size=48"],
    "sac": ["--hp", "learning_starts=0", "--hp", "batch_size=32"],
    "td3": ["--hp", "learning_starts=0", "--hp", "batch_size=32"],
    "tqc": ["--hp", "learning_starts=0", "--hp", "batch_size=32"],
    "crossq": ["--hp", "learning_starts=0", "--hp", "batch_size=32",
               "--hp", "policy_kwargs={net_arch: {pi: [32], qf: [64]}}"],
}


def _train(run_dir, algo="ppo", timesteps=64, extra=()):
    return train.main(["--algo", algo, *TINY[algo], "--n-envs", "1", "--timesteps",
                       str(timesteps), "--run-dir", str(run_dir), "--set", "max_cycles=20",
                       "--eval-episodes", "2", "--no-progress", "-o", "checkpoint.every=32",
                       "-o", "log.every=16", *extra])


def _sb3_leftovers(folder):
    return [n for n in os.listdir(folder) if n.startswith("SB3-")]


def test_shipped_configs_are_valid_and_versioned():
    names = sorted(f[:-5] for f in os.listdir(CONFIG_DIR) if f.endswith(".yaml"))
    assert {"ppo", "sac", "td3", "bc", "tqc"} <= set(names)
    for name in names:  # <algo>.yaml (ppo_caps), or <algo>_<variant>.yaml (ppo_robust)
        cfg = load_config(os.path.join(CONFIG_DIR, f"{name}.yaml"))
        assert cfg["version"] == 1 and cfg["algo"] in (name, name.split("_")[0])


@pytest.mark.parametrize("algo", sorted(TINY))
def test_smoke_train_save_load_evaluate(tmp_path, algo, capsys):
    run = tmp_path / "run"
    assert _train(run, algo) == 0
    for name in ("model.zip", "vecnormalize.npz", "run.json", "config.yaml",
                 "learning_curve.csv", "comparison.json", "comparison.md",
                 "evaluation/model.json", "evaluation/expert.json"):
        assert (run / name).is_file(), name
    info = json.loads((run / "run.json").read_text())
    assert info["algo"] == algo and info["status"] == "finished"
    assert info["num_timesteps"] >= 64 and info["scenario"] == "triangle"
    assert list_checkpoints(str(run / "checkpoints"))[-1].timesteps == info["num_timesteps"]
    assert any(f.startswith("events.out.tfevents") for _, _, files in os.walk(run / "tb")
               for f in files)
    # evaluate loads the model by path alone: algorithm and scenario from run.json,
    # VecNormalize statistics from beside the model (also for a checkpoint)
    out = tmp_path / "eval.json"
    capsys.readouterr()
    ckpt = latest_checkpoint(str(run / "checkpoints"))
    for policy in (run / "model.zip", ckpt.model):
        assert evaluate.main(["--policy", str(policy), "--episodes", "2", "--set",
                              "max_cycles=20", "--out", str(out)]) == 0
        res = json.loads(out.read_text())
        assert res["policy"]["algo"] == algo and res["policy"]["vecnormalize_path"]
        assert res["scenario"] == "triangle"
    cmp = json.loads((run / "comparison.json").read_text())
    assert cmp["labels"][0] == "expert" and cmp["same_seeds"]
    if algo == "ppo":  # a model for the triangle cannot run where observations differ
        assert evaluate.main(["--policy", str(run), "--scenario", "triangle_obstacle"]) == 2
        assert "observes (15,) per robot" in capsys.readouterr().err
    assert _sb3_leftovers(tmp_path) == []  # TMPDIR (tests/conftest.py) holds no SB3-* logs


def test_resume_continues_the_step_count(tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(run, timesteps=64) == 0
    first = json.loads((run / "run.json").read_text())["num_timesteps"]
    assert first == 96  # one PPO rollout: n_steps 32 x 3 robot rows
    assert train.main(["--run-dir", str(run), "--resume", "--timesteps", "160",
                       "--no-progress"]) == 0
    info = json.loads((run / "run.json").read_text())
    assert info["num_timesteps"] == 192 and info["status"] == "finished"
    assert f"from {first} timesteps" in capsys.readouterr().out
    stamps = [c.timesteps for c in list_checkpoints(str(run / "checkpoints"))]
    assert stamps[-1] == 192 and stamps == sorted(stamps) and len(stamps) <= 3
    assert sorted(os.listdir(run / "tb")) == ["PPO_1"]  # the same TensorBoard run continues
    import csv

    with open(run / "learning_curve.csv") as fh:
        steps = [int(r["timesteps"]) for r in csv.DictReader(fh)]
    assert steps == sorted(steps) and steps[-1] > first
    # from an older checkpoint: the newer one is gone (e.g. the run died writing it)
    newest = latest_checkpoint(str(run / "checkpoints"))
    for p in (newest.model, newest.vecnormalize):
        os.unlink(p)
    older = latest_checkpoint(str(run / "checkpoints")).timesteps
    assert train.main(["--run-dir", str(run), "--resume", "--no-progress", "--timesteps", "250",
                       "--eval-episodes", "0"]) == 0
    assert f"from {older} timesteps" in capsys.readouterr().out
    info = json.loads((run / "run.json").read_text())
    assert info["num_timesteps"] == older + 96 and info["timesteps"] == 250


def test_interrupted_checkpoint_write_leaves_no_corrupt_file(tmp_path):
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    assert _train(run, extra=["--eval-episodes", "0"]) == 0
    folder = str(run / "checkpoints")
    before = sorted(os.listdir(folder))
    good = latest_checkpoint(folder)

    class DiesWhileSaving:
        num_timesteps = 10**6

        def save(self, fh):
            fh.write(b"PK\x03\x04 half a zip file")
            raise KeyboardInterrupt  # killed mid-write

    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(DiesWhileSaving(), None, folder, keep=3)
    assert sorted(os.listdir(folder)) == before  # nothing new, no temporary file left
    assert latest_checkpoint(folder) == good
    PPO.load(good.model, device="cpu")  # the previous checkpoint is intact


def test_interrupted_training_saves_a_checkpoint_and_resumes(tmp_path, monkeypatch):
    original = sb3_train.LearningCurveCallback._on_step

    def interrupt(self):
        if self.model.num_timesteps > 100:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(sb3_train.LearningCurveCallback, "_on_step", interrupt)
    run = tmp_path / "run"
    assert _train(run, timesteps=400) == 130  # the CLI reports the interruption
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "interrupted"
    saved = latest_checkpoint(str(run / "checkpoints")).timesteps
    assert saved == info["num_timesteps"] > 96
    monkeypatch.setattr(sb3_train.LearningCurveCallback, "_on_step", original)
    assert train.main(["--run-dir", str(run), "--resume", "--no-progress",
                       "--eval-episodes", "0"]) == 0
    assert json.loads((run / "run.json").read_text())["num_timesteps"] >= 400


@pytest.mark.parametrize("argv,message", [
    (["--algo", "dqn"], "error: algo: unknown algorithm 'dqn'"),
    ([], "error: algo: pass --algo"),
    (["--algo", "ppo", "--hp", "n_stepz=3"], "error: hyperparams.n_stepz: unknown for PPO"),
    (["--algo", "ppo", "--set", "nokey=3"], "error: nokey: unknown configuration key"),
    (["--algo", "ppo", "--scenario", "nope"], "error: scenario: unknown name"),
    (["--algo", "ppo", "--timesteps", "many"], "error: argument --timesteps"),
    (["--algo", "ppo", "--max-minutes", "soon"], "error: argument --max-minutes"),
    (["--algo", "ppo", "-o", "bogus=1"], "error: bogus: unknown config key"),
    (["--algo", "ppo", "-o", "eval.episodez=1"], "error: eval.episodez: unknown key"),
    (["--config", "missing.yaml"], "error: config: no such file"),
    (["--resume"], "error: --resume: pass the --run-dir"),
    (["--resume", "--run-dir", "RUN"], "error: run-dir:"),
    (["--resume", "--run-dir", "RUN", "--seed", "3"], "error: --resume: --seed cannot be"),
    (["--algo", "bc", "--init-from-expert"], "error: --init-from-expert: bc already"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, message):
    argv = [str(tmp_path / "run") if a == "RUN" else a for a in argv]
    if "--resume" in argv and "--seed" not in argv:
        (tmp_path / "run").mkdir()
        with open(os.path.join(CONFIG_DIR, "ppo.yaml")) as fh:
            (tmp_path / "run" / "config.yaml").write_text(fh.read())
    assert train.main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message), err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_bad_config_file(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_text("version: 7\nalgo: ppo\n")
    assert train.main(["--config", str(path)]) == 2
    assert capsys.readouterr().err.startswith("error: version:")
    path.write_text("version: 1\nalgo: ppo\nhyperparams: [1, 2\n")
    assert train.main(["--config", str(path)]) == 2
    assert capsys.readouterr().err.startswith("error: config: cannot read")


def test_existing_run_is_not_overwritten(tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(run, extra=["--eval-episodes", "0"]) == 0
    assert _train(run) == 2
    assert "already holds a run" in capsys.readouterr().err


def test_max_minutes_stops_cleanly_and_compares(tmp_path):
    run = tmp_path / "run"
    assert _train(run, timesteps=10**7, extra=["--max-minutes", "0.002"]) == 0
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "time_limit" and 0 < info["num_timesteps"] < 10**7
    assert (run / "comparison.md").is_file() and (run / "model.zip").is_file()


def test_sigterm_saves_a_checkpoint(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    argv = [sys.executable, "-m", "baselines.train", "--algo", "ppo", *TINY["ppo"], "--n-envs",
            "1", "--timesteps", str(10**7), "--run-dir", str(run), "--no-progress",
            "-o", "checkpoint.every=32"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": os.getcwd()})
    deadline = time.time() + 180  # a loaded CI worker can take over a minute to the first one
    while not list_checkpoints(str(run / "checkpoints")) and time.time() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "error: interrupted"
    assert "Traceback" not in err
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "interrupted"
    assert latest_checkpoint(str(run / "checkpoints")).timesteps == info["num_timesteps"]


def test_a_shipped_config_says_before_training_which_scenario_it_cannot_run(tmp_path, capsys):
    """ppo.yaml's wide starts (+-0.25 m) leave procedural no task that passes its rejection
    rules: train stops before building a model, naming the overrides and the fix, and
    the suggested override runs."""
    run = tmp_path / "proc"
    assert train.main(["--algo", "ppo", "--scenario", "procedural", "--timesteps", "64",
                       "--run-dir", str(run), "--eval-episodes", "0", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "init_position_noise=0.25" in err and "--set init_position_noise=0.05" in err
    assert not (run / "model.zip").exists()
    from baselines.training_config import check_scenario

    check_scenario({"scenario": "procedural", "env": {"init_position_noise": 0.05}, "seed": 0},
                   "ppo.yaml")
