"""``python -m baselines.export``: a trained policy as a file another runtime can run.

Examples::

    python -m baselines.export --policy results/triangle/ppo_plain_s0 --scenario triangle \\
        --format onnx --out policy.onnx

``--format onnx`` (:func:`export_onnx`) writes the deterministic actor of an SB3 model
(a run directory, a model ``.zip`` or a checkpoint, loaded by
:func:`baselines.policies.load_actor` exactly as ``baselines.evaluate`` loads it) as one
ONNX graph from per-robot observation rows to normalised actions:

1. observation normalisation with the run's ``VecNormalize`` statistics, when it
   normalised observations: ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs,
   clip_obs)`` in float64, then float32, as :class:`formation_envs.actors.ModelPolicy`
   does (float32 rows through ``VecNormalize.normalize_obs``, cast back to float32);
2. the policy network's deterministic action: the mean of the Gaussian (PPO / A2C
   ``ActorCriticPolicy``; with gSDE the mean as well, the noise is not part of it);
3. what SB3's ``predict`` does to it: for a Box action space, clipping to its bounds, or,
   for a squashed policy (``squash_output``), ``tanh`` and the rescaling to the bounds.

Input ``obs``: ``(batch, obs_dim)`` float32; output ``action``: ``(batch, 2)`` float32,
in ``[-1, 1]`` (a residual policy's output is its residual, as in training: the
graph's metadata says ``action_mode``). The file's ``metadata_props`` record the
scenario, the policy and the action interface.

``--format robotarium`` (:func:`baselines.robotarium_export.export_robotarium`) writes one
standalone Python script for the Robotarium that imports only ``rps`` and ``numpy`` (and
``math``, ``argparse``, ``sys``), with the task and the policy (``expert``, or an SB3
PPO / A2C ``MlpPolicy`` run, direct or residual) inlined; a scenario name gets
``preset=robotarium`` by itself, a run must have been trained with it::

    python -m baselines.export --policy expert --scenario triangle --format robotarium \\
        --out experiment.py
    python experiment.py --no-figure        # headless under rps, as fast as it can

torch and onnx (the ``robotarium`` extra) are imported only when a model is exported.
More formats go into :data:`FORMATS`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from formation_envs.config import ScenarioConfig

from .cli import ArgumentParser, run
from .overrides import make_config, parse_overrides, resolve_scenario
from .policies import NAMED_POLICIES, find_model, is_named, load_actor, policy_config
from .robotarium_export import export_robotarium
from .runs import read_run_file

#: The hint for a missing torch / onnx.
ONNX_HINT = "pip install 'formation-envs[robotarium]'"
#: ONNX opset of the exported graphs.
OPSET = 17
#: Names of the graph's input and output.
INPUT_NAME, OUTPUT_NAME = "obs", "action"


def _import_onnx() -> tuple[Any, Any]:
    """``(torch, onnx)``, or an ``ImportError`` that says what to install."""
    try:
        import onnx
        import torch
    except ImportError as exc:
        raise ImportError(f"--format onnx: needs torch and onnx: {ONNX_HINT} ({exc})") from exc
    return torch, onnx


def _not_a_network(spec: str) -> ValueError:
    if spec == "expert":
        return ValueError("policy: the expert is not a network; use --format robotarium")
    return ValueError(f"policy: {spec!r} is not a network; --format onnx exports a trained "
                      "SB3 model (a run directory, a model .zip or a checkpoint)")


def _actor_module(torch: Any, model: Any, vecnormalize: Any) -> Any:
    """The ``torch.nn.Module`` ``obs rows -> deterministic actions`` of an SB3 model."""
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy

    policy = model.policy
    if not isinstance(policy, ActorCriticPolicy):
        raise ValueError(f"policy: --format onnx exports actor-critic policies (PPO, A2C), "
                         f"not {type(policy).__name__}")
    space = model.action_space
    if not isinstance(space, spaces.Box):
        raise ValueError(f"policy: --format onnx needs a Box action space, not {space}")
    norm = vecnormalize is not None and bool(getattr(vecnormalize, "norm_obs", False))

    class Actor(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy
            self.norm = norm
            self.squash = bool(policy.squash_output)
            self.register_buffer("low", torch.as_tensor(np.asarray(space.low, np.float32)))
            self.register_buffer("high", torch.as_tensor(np.asarray(space.high, np.float32)))
            if norm:
                rms = vecnormalize.obs_rms
                mean = np.asarray(rms.mean, dtype=np.float64)
                std = np.sqrt(np.asarray(rms.var, dtype=np.float64) + float(vecnormalize.epsilon))
                self.register_buffer("mean", torch.as_tensor(mean))
                self.register_buffer("std", torch.as_tensor(std))
                self.clip = float(vecnormalize.clip_obs)

        def forward(self, obs: Any) -> Any:
            x = obs
            if self.norm:  # VecNormalize.normalize_obs in float64, as numpy does it
                x = torch.clamp((obs.to(torch.float64) - self.mean) / self.std,
                                -self.clip, self.clip).to(torch.float32)
            features = self.policy.extract_features(x, self.policy.pi_features_extractor)
            latent = self.policy.mlp_extractor.forward_actor(features)
            action = self.policy.action_net(latent)  # the Gaussian's mean (gSDE too)
            if self.squash:  # squashed: tanh, then SB3's unscale_action to the bounds
                action = torch.tanh(action)
                return self.low + 0.5 * (action + 1.0) * (self.high - self.low)
            return torch.minimum(torch.maximum(action, self.low), self.high)  # predict's clip

    module = Actor()
    module.eval()
    return module


def _torch_export(torch: Any, module: Any, obs_dim: int, out: str) -> str:
    """Write ``module`` to ``out``; returns the exporter that worked.

    The TorchScript exporter (``dynamo=False``) is tried first; torch 2.13 CPU exports
    these MLPs with it (checked 2026-12, onnx 1.24, onnxscript 0.7.2). The dynamo
    exporter (needs onnxscript) is the fallback.
    """
    import warnings

    dummy = torch.zeros((2, obs_dim), dtype=torch.float32)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*legacy TorchScript-based ONNX export",
                                    category=DeprecationWarning)
            torch.onnx.export(module, (dummy,), out, input_names=[INPUT_NAME],
                              output_names=[OUTPUT_NAME], opset_version=OPSET,
                              dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
                              dynamo=False)
        return "torchscript"
    except Exception as first:  # removed or failing legacy exporter: try dynamo
        try:
            batch = torch.export.Dim("batch")
            with torch.no_grad():
                program = torch.onnx.export(module, (dummy,), input_names=[INPUT_NAME],
                                            output_names=[OUTPUT_NAME], opset_version=OPSET,
                                            dynamic_shapes=({0: batch},), dynamo=True)
            program.save(out)
        except ImportError as exc:
            raise ImportError(f"--format onnx: the dynamo exporter needs onnxscript: "
                              f"{ONNX_HINT} ({exc}; the TorchScript exporter failed: "
                              f"{first})") from exc
        return "dynamo"


def export_onnx(policy: str, config: ScenarioConfig, out: str | os.PathLike[str],
                algo: str | None = None) -> dict[str, Any]:
    """Export the deterministic actor of an SB3 model to an ONNX file (module docstring).

    Args:
        policy: A run directory, a model ``.zip`` or a checkpoint (SB3).
        config: The scenario the model runs in (its observation size is checked).
        out: The ``.onnx`` file to write (replaced atomically).
        algo: Algorithm of a model without ``run.json``.

    Returns:
        What was written: ``{"path", "obs_dim", "act_dim", "normalised", "exporter",
        "metadata"}``.

    Raises:
        ImportError: torch or onnx is missing (with the install hint).
        ValueError: a named policy (not a network), an RLlib model, an unsupported
            SB3 policy, or a model that cannot be loaded.
    """
    if is_named(policy):
        raise _not_a_network(policy)
    torch, onnx = _import_onnx()
    actor, info = load_actor(policy, config, algo=algo, deterministic=True)
    if info.framework is not None:
        raise ValueError(f"policy: --format onnx exports SB3 models; {policy} is an "
                         f"{info.framework} model")
    model, vecnormalize = actor.model, actor.vecnormalize
    module = _actor_module(torch, model, vecnormalize)
    obs_dim = int(model.observation_space.shape[0])
    act_dim = int(model.action_space.shape[0])
    out = os.fspath(out)
    folder = os.path.dirname(os.path.abspath(out))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(out)}.{os.getpid()}.tmp.onnx")
    try:
        exporter = _torch_export(torch, module, obs_dim, tmp)
        graph = onnx.load(tmp)
        onnx.checker.check_model(graph)
        cfg = policy_config(config, info)
        metadata = {"formation_envs.policy": json.dumps(info.to_json(), sort_keys=True),
                    "formation_envs.scenario": cfg.name,
                    "formation_envs.action_mode": cfg.action_mode,
                    "formation_envs.residual_scale": json.dumps(info.residual_scale),
                    "formation_envs.obs_normalised": json.dumps(module.norm),
                    "formation_envs.exporter": exporter}
        del graph.metadata_props[:]
        for key, value in metadata.items():
            graph.metadata_props.add(key=key, value=value)
        onnx.save(graph, tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return {"path": out, "obs_dim": obs_dim, "act_dim": act_dim, "normalised": module.norm,
            "exporter": exporter, "metadata": metadata}


#: ``--format`` name -> ``exporter(policy, config, out, algo) -> summary``.
FORMATS: dict[str, Callable[..., Mapping[str, Any]]] = {
    "onnx": export_onnx,
    "robotarium": export_robotarium,
}


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m baselines.export",
        description="Export a trained policy (the deterministic actor of an SB3 run) for "
                    "another runtime, or a policy and its scenario as a standalone rps "
                    "script for the Robotarium (--format robotarium, also --policy expert).",
    )
    parser.add_argument("--policy", required=True,
                        help="PATH of an SB3 run directory, model .zip or checkpoint "
                             f"({' | '.join(NAMED_POLICIES)} are not networks; "
                             "--format robotarium also takes expert)")
    parser.add_argument("--scenario", help="scenario name or Gymnasium ID (default: the "
                        "model's training scenario)")
    parser.add_argument("--format", choices=tuple(FORMATS), default="onnx",
                        help="what to write")
    parser.add_argument("--out", required=True, help="the file to write")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="config override (default: the training run's overrides)")
    parser.add_argument("--algo", help="algorithm of a model without run.json")
    parser.add_argument("--task-seed", type=int, default=None, metavar="SEED",
                        help="--format robotarium on procedural: export the task drawn at "
                             "reset(seed=SEED)")
    parser.add_argument("--quiet", action="store_true", help="print nothing")
    return parser


def _main(args: argparse.Namespace) -> int:
    robotarium = args.format == "robotarium"
    if args.task_seed is not None and not robotarium:
        raise ValueError("--task-seed: only --format robotarium writes a task")
    if is_named(args.policy):
        if not robotarium:
            raise _not_a_network(args.policy)
        if not args.scenario:
            raise ValueError("--scenario: --policy expert needs a scenario name")
        trained: dict[str, Any] = {}
        overrides = parse_overrides(args.overrides)
        overrides.setdefault("preset", "robotarium")  # a named scenario: refit it
    else:
        _, run_dir = find_model(args.policy)
        trained = (read_run_file(run_dir) if run_dir else None) or {}
        overrides = parse_overrides(args.overrides) if args.overrides else (
            trained.get("overrides") or {})
    scenario = args.scenario or trained.get("scenario")
    if not scenario:
        raise ValueError(f"--scenario: {args.policy} has no run.json that names its scenario; "
                         "pass --scenario")
    config = make_config(resolve_scenario(scenario), overrides)
    extra = {"task_seed": args.task_seed} if robotarium else {}
    summary = FORMATS[args.format](args.policy, config, args.out, algo=args.algo, **extra)
    if not args.quiet and robotarium:
        print(f"wrote {summary['path']} (robotarium: {summary['policy']} on "
              f"{summary['scenario']}, {summary['m']} robots, {summary['action_mode']} actions, "
              f"safety {summary['safety']}; run it with python {summary['path']} [--no-figure])")
    elif not args.quiet:
        norm = "with" if summary.get("normalised") else "without"
        print(f"wrote {summary['path']} ({args.format}: obs ({summary['obs_dim']},) -> action "
              f"({summary['act_dim']},), {norm} observation normalisation)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (2 with a one-line ``error:`` for bad input)."""
    return run(_main, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
