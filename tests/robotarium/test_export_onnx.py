"""The ONNX export of a committed SB3 run: onnxruntime's actions equal the model's own
deterministic actions on observations the policy itself visits."""

from __future__ import annotations

import os

import numpy as np
import pytest

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")
pytest.importorskip("stable_baselines3")

from baselines import export  # noqa: E402
from baselines.overrides import make_config  # noqa: E402
from baselines.policies import load_actor, policy_config  # noqa: E402
from baselines.runs import read_run_file  # noqa: E402
from formation_envs.rollout import record_episodes  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
#: The smallest committed run (plain PPO), and a gSDE one of the same scenario.
RUNS = ("results/triangle/ppo_plain_s0", "results/triangle/ppo_s0")
ROWS = 200
TOLERANCE = 1e-5


def _observations(config, actor) -> np.ndarray:
    """``ROWS`` per-robot observation rows visited by ``actor`` (2 episodes)."""
    seen: list[np.ndarray] = []

    def hook(sim, obs, controls, active):
        seen.append(np.array(obs, dtype=np.float64).reshape(-1, obs.shape[-1]))

    steps = -(-ROWS // (2 * config.m))
    record_episodes(config, actor, [11, 12], steps=steps, hook=hook)
    return np.concatenate(seen)[:ROWS]


@pytest.mark.parametrize("run_dir", RUNS)
def test_onnx_matches_the_models_deterministic_actions(tmp_path, run_dir):
    run_dir = os.path.join(ROOT, run_dir)
    run = read_run_file(run_dir)
    config = make_config(run["scenario"], run.get("overrides") or {})
    actor, info = load_actor(run_dir, config)
    config = policy_config(config, info)
    out = tmp_path / "policy.onnx"
    summary = export.export_onnx(run_dir, config, out)
    assert summary["normalised"] and summary["obs_dim"] == 15 and summary["act_dim"] == 2
    assert summary["exporter"] in ("torchscript", "dynamo")

    obs = _observations(config, actor).astype(np.float32)
    assert obs.shape == (ROWS, 15)
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["obs"]
    assert [o.name for o in session.get_outputs()] == ["action"]
    onnx_actions = session.run(None, {"obs": obs})[0]
    assert onnx_actions.shape == (ROWS, 2) and onnx_actions.dtype == np.float32

    # the evaluation path: float32 rows, VecNormalize.normalize_obs, float32, predict
    normalised = np.asarray(actor.vecnormalize.normalize_obs(obs), dtype=np.float32)
    model_actions, _ = actor.model.predict(normalised, deterministic=True)
    diff = float(np.abs(onnx_actions - model_actions).max())
    print(f"{run_dir}: max |onnx - model| = {diff:.3g} over {ROWS} rows ({summary['exporter']})")
    assert diff <= TOLERANCE
    via_actor, _ = actor.predict(obs)  # ModelPolicy, as evaluate runs it
    assert float(np.abs(onnx_actions - via_actor).max()) <= TOLERANCE
    # a batch of one works as well (dynamic batch axis)
    single = session.run(None, {"obs": obs[:1]})[0]
    assert np.abs(single - model_actions[:1]).max() <= TOLERANCE
