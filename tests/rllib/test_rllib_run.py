"""``python -m baselines.train --framework rllib`` on a tiny budget with 2 env runners on a local
``ray.init(num_cpus=2)``: a short run, its checkpoints, a resume that continues the iteration
count, evaluation through baselines.evaluate (checked against RLlib's own module API stepping
the PettingZoo env, behind RLlib's own observation filter), per-robot policies, the time limit,
and bad input."""

from __future__ import annotations

import csv
import json
import os
import shutil

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import formation_envs
from baselines import compare, evaluate, train
from baselines.policies import ALGORITHM_MODULE_PATH, FILTER_STATE_PATH
from baselines.rllib_train import list_checkpoints

#: 2 iterations of 300 env steps: 1800 robot-steps on the 3-robot triangle.
STEPS_PER_ITER = 300 * 3
TINY = ["--hp", "train_batch_size_per_learner=300", "--hp", "minibatch_size=300",
        "--hp", "num_epochs=1", "-o", "model={fcnet_hiddens: [16]}", "--set", "max_cycles=50",
        "-o", "num_envs_per_env_runner=1", "--no-progress"]


def _train(run_dir, *extra):
    return train.main(["--framework", "rllib", "--algo", "ppo", "--scenario", "triangle",
                       "--num-env-runners", "2", "--run-dir", str(run_dir), *TINY, *extra])


def _info(run_dir):
    return json.loads((run_dir / "run.json").read_text())


def _error(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(err) == 1, err
    return err[0]


@pytest.fixture(scope="module")
def trained(ray_local, tmp_path_factory):
    """A run of 2 iterations with a checkpoint after each and a 2-episode comparison."""
    run = tmp_path_factory.mktemp("rllib") / "run"
    assert _train(run, "--timesteps", str(2 * STEPS_PER_ITER), "--eval-episodes", "2",
                  "-o", f"checkpoint.every={STEPS_PER_ITER}", "-o", "checkpoint.keep=3",
                  "-o", "log.every=1") == 0
    return run


def _ray_filters(checkpoint):
    """``agent -> filter``: RLlib's own ``MeanStdFilter`` objects rebuilt from an Algorithm
    checkpoint's connector state (RLlib's arithmetic, not baselines')."""
    import pickle

    import tree
    from ray.rllib.utils.filter import MeanStdFilter, RunningStat

    with open(os.path.join(checkpoint, FILTER_STATE_PATH), "rb") as fh:
        state = pickle.load(fh)
    filters = {}
    for agent, entry in state.items():
        f = MeanStdFilter(entry["shape"], demean=entry["de_mean_to_zero"],
                          destd=entry["de_std_to_one"], clip=entry["clip_by_value"])
        f.running_stats = tree.unflatten_as(
            f.shape, [RunningStat.from_state(s) for s in entry["running_stats"]])
        filters[agent] = f
    return filters


def _module_returns(module_dir, seeds, max_cycles=50, checkpoint=None):
    """Per-episode returns of RLlib's own inference API (``RLModule.from_checkpoint``,
    ``forward_inference``, the deterministic action distribution) stepping the PettingZoo
    ParallelEnv, each observation through the checkpoint's ``MeanStdFilter``: an evaluation
    loop independent of baselines.rollout and of baselines' filter."""
    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule

    multi = RLModule.from_checkpoint(str(module_dir))
    filters = _ray_filters(checkpoint) if checkpoint else {}
    out = []
    for seed in seeds:
        env = formation_envs.parallel_env("triangle", max_cycles=max_cycles)
        obs, _ = env.reset(seed=seed)
        total = 0.0
        while env.agents:
            actions = {}
            for agent, o in obs.items():
                if filters:
                    o = filters[agent](o, update=False)
                module = multi["shared"] if "shared" in multi else multi[agent]
                with torch.no_grad():
                    logits = module.forward_inference(
                        {"obs": torch.as_tensor(o[None])})["action_dist_inputs"]
                dist = module.get_inference_action_dist_cls().from_logits(logits)
                actions[agent] = np.clip(dist.to_deterministic().sample().numpy()[0], -1, 1)
            obs, rewards, _, _, _ = env.step(actions)
            total += float(np.mean(list(rewards.values())))
        out.append(total)
    return out


def test_train_writes_a_complete_run(trained):
    info = _info(trained)
    assert info["framework"] == "rllib" and info["algo"] == "ppo"
    assert info["status"] == "finished" and info["training_iteration"] == 2
    assert info["num_timesteps"] == 2 * STEPS_PER_ITER and info["num_env_steps"] == 600
    assert info["num_env_runners"] == 2 and info["policies"] == "shared"
    assert info["policy_mapping"] == dict.fromkeys(["robot_0", "robot_1", "robot_2"], "shared")
    stamps = [t for t, _ in list_checkpoints(str(trained / "checkpoints"))]
    assert stamps == [STEPS_PER_ITER, 2 * STEPS_PER_ITER]
    names = os.listdir(trained / "checkpoints")
    assert not [n for n in names if n.startswith(".")]  # no temporary folder left behind
    assert (trained / "model" / "shared" / "module_state.pkl").is_file()
    with open(trained / "learning_curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["timesteps"]) for r in rows] == stamps
    assert all(np.isfinite(float(r["ep_return_mean"])) for r in rows)
    events = [f for _, _, files in os.walk(trained / "tb") for f in files]
    assert any(f.startswith("events.out.tfevents") for f in events)
    cmp = json.loads((trained / "comparison.json").read_text())
    assert cmp["labels"] == ["expert", "rllib-ppo:run"] and cmp["same_seeds"]


def test_evaluate_runs_the_module_on_the_expert_seeds(trained, tmp_path):
    out = tmp_path / "eval.json"
    assert evaluate.main(["--policy", str(trained), "--episodes", "2", "--seed", "5",
                          "--set", "max_cycles=50", "--out", str(out), "--quiet"]) == 0
    res = json.loads(out.read_text())
    assert res["policy"]["framework"] == "rllib" and res["seeds"] == [5, 6]
    # the final model is the last checkpoint's: its filter is RLlib's state of that checkpoint
    last = list_checkpoints(str(trained / "checkpoints"))[-1][1]
    expected = _module_returns(trained / "model", [5, 6], checkpoint=last)
    got = [ep["return"] for ep in res["per_episode"]]
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    # without the filter the module acts differently: the statistics matter to this check
    unfiltered = _module_returns(trained / "model", [5, 6])
    assert not np.allclose(unfiltered, expected, rtol=1e-5, atol=1e-6)
    # a checkpoint folder evaluates to the same numbers as model/
    assert evaluate.main(["--policy", last, "--episodes", "2", "--seed", "5",
                          "--set", "max_cycles=50", "--out", str(out), "--quiet"]) == 0
    again = json.loads(out.read_text())
    assert again["policy"]["model_path"].endswith(ALGORITHM_MODULE_PATH)
    assert [ep["return"] for ep in again["per_episode"]] == got


def test_compare_accepts_the_run_folder(trained, tmp_path):
    assert compare.main([str(trained), "--episodes", "2", "--set", "max_cycles=50",
                         "--out-dir", str(tmp_path / "cmp"), "--no-plots"]) == 0
    doc = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert doc["labels"] == ["expert", "rllib-ppo:run"]


def test_resume_continues_iterations_and_steps(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    capsys.readouterr()
    assert train.main(["--run-dir", str(run), "--resume", "--timesteps",
                       str(3 * STEPS_PER_ITER), "--eval-episodes", "0"]) == 0
    assert f"from {2 * STEPS_PER_ITER} timesteps (iteration 2)" in capsys.readouterr().out
    info = _info(run)
    assert info["training_iteration"] == 3 and info["num_timesteps"] == 3 * STEPS_PER_ITER
    assert info["status"] == "finished" and info["framework"] == "rllib"
    stamps = [t for t, _ in list_checkpoints(str(run / "checkpoints"))]
    assert stamps == [STEPS_PER_ITER, 2 * STEPS_PER_ITER, 3 * STEPS_PER_ITER]
    with open(run / "learning_curve.csv") as fh:
        steps = [int(r["timesteps"]) for r in csv.DictReader(fh)]
    assert steps == [STEPS_PER_ITER, 2 * STEPS_PER_ITER, 3 * STEPS_PER_ITER]
    assert sorted(os.listdir(run / "tb")) == ["RLLIB_PPO_1"]  # the same TensorBoard run goes on
    assert "shared" in os.listdir(run / "model")


def test_per_robot_policies_and_time_limit(ray_local, tmp_path):
    """One module per robot, sampled without env runner processes, stopped by --max-minutes."""
    run = tmp_path / "per_robot"
    # 1e-4 minutes: the budget is spent after the first iteration
    assert _train(run, "-o", "policies=per_robot", "--timesteps", "100000", "--max-minutes",
                  "0.0001", "--eval-episodes", "0", "--num-env-runners", "0") == 0
    info = _info(run)
    assert info["status"] == "time_limit" and info["training_iteration"] == 1
    assert info["policy_mapping"] == {f"robot_{i}": f"robot_{i}" for i in range(3)}
    assert info["num_env_runners"] == 0  # sampled in the learner's process
    assert sorted(os.listdir(run / "model")) == sorted(
        ["class_and_ctor_args.pkl", "metadata.json", "module_state.pkl",
         "observation_filter.npz", "robot_0", "robot_1", "robot_2"])
    out = tmp_path / "eval.json"
    assert evaluate.main(["--policy", str(run), "--episodes", "1", "--set", "max_cycles=50",
                          "--out", str(out), "--quiet"]) == 0
    got = json.loads(out.read_text())["per_episode"][0]["return"]
    last = list_checkpoints(str(run / "checkpoints"))[-1][1]
    np.testing.assert_allclose(got, _module_returns(run / "model", [0], checkpoint=last)[0],
                               rtol=1e-5, atol=1e-6)


def test_a_run_trained_behind_the_filter_refuses_to_load_without_its_file(trained, tmp_path,
                                                                          capsys):
    """Without ``model/observation_filter.npz`` the modules would see unnormalised
    observations and act on them without complaint (the committed RLlib row did, from a
    clone where git had ignored the file): the run's ``obs_filter`` makes it an error."""
    assert _info(trained)["obs_filter"] is True
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    os.remove(run / "model" / "observation_filter.npz")
    capsys.readouterr()
    assert evaluate.main(["--policy", str(run), "--episodes", "1", "--set", "max_cycles=50",
                          "--out", str(tmp_path / "eval.json"), "--quiet"]) == 2
    assert "obs_filter true), but observation_filter.npz is missing" in _error(capsys)
    assert not (tmp_path / "eval.json").exists()


def test_run_without_observation_filter(ray_local, tmp_path):
    """``obs_filter: false``: no filter file, and the modules see the raw observations."""
    run = tmp_path / "raw"
    assert _train(run, "-o", "obs_filter=false", "--timesteps", str(STEPS_PER_ITER),
                  "--eval-episodes", "0", "--num-env-runners", "0") == 0
    assert "observation_filter.npz" not in os.listdir(run / "model")
    assert _info(run)["obs_filter"] is False
    last = list_checkpoints(str(run / "checkpoints"))[-1][1]
    assert not os.path.exists(os.path.join(last, FILTER_STATE_PATH))
    out = tmp_path / "eval.json"
    assert evaluate.main(["--policy", str(run), "--episodes", "1", "--set", "max_cycles=50",
                          "--out", str(out), "--quiet"]) == 0
    got = json.loads(out.read_text())["per_episode"][0]["return"]
    np.testing.assert_allclose(got, _module_returns(run / "model", [0])[0], rtol=1e-5, atol=1e-6)


def test_more_runners_than_cpus_is_refused(ray_local, tmp_path, capsys):
    assert _train(tmp_path / "run", "--num-env-runners", "3") == 2
    assert "num_env_runners: 3 env runners need 3 CPUs" in _error(capsys)
    assert not (tmp_path / "run").exists()


def test_corrupt_checkpoint_and_model(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    last = list_checkpoints(str(run / "checkpoints"))[-1][1]
    with open(os.path.join(last, "learner_group", "learner", "state.pkl"), "wb") as fh:
        fh.write(b"not a pickle")
    capsys.readouterr()
    assert train.main(["--run-dir", str(run), "--resume", "--timesteps", "99999",
                       "--eval-episodes", "0"]) == 2
    assert _error(capsys).startswith(f"error: checkpoint: cannot load {last}")
    with open(run / "model" / "shared" / "module_state.pkl", "wb") as fh:
        fh.write(b"\x80\x04garbage")
    assert evaluate.main(["--policy", str(run), "--episodes", "1"]) == 2
    assert "model: cannot load the RLlib modules" in _error(capsys)
