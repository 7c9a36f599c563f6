#!/usr/bin/env python
"""Long runs over the batched vector env: NaN count, resets, throughput.

Runs the random and the expert policy over every scenario in turn (a batch of ``B``
copies each, with autoreset), for at least ``--agent-steps`` robot-steps per policy,
and counts non-finite values in observations, rewards and infos (must be 0).

Usage::

    python benchmarks/long_run.py                      # 1e7 agent-steps per policy
    python benchmarks/long_run.py --max-cycles 100     # 100-step episodes: many autoresets
    python benchmarks/long_run.py --agent-steps 1e5    # about what the test runs
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import formation_envs as fe
from formation_envs.envs.vector import FormationVectorEnv


def _nonfinite(tree) -> int:
    if isinstance(tree, dict):
        return sum(_nonfinite(v) for k, v in tree.items() if not k.startswith("_"))
    arr = np.asarray(tree)
    return int(np.size(arr) - np.isfinite(arr).sum()) if arr.dtype.kind == "f" else 0


def long_run(policy: str, agent_steps: float, batch: int = 512, seed: int = 0,
             scenario_names: list[str] | None = None, max_cycles: int | None = None) -> dict:
    """Run ``policy`` for at least ``agent_steps`` robot-steps; return the tallies.

    ``max_cycles`` shortens the episodes (more resets in a short run).
    """
    names = scenario_names or fe.scenarios.names()
    per_scenario = agent_steps / len(names)
    totals = {"policy": policy, "agent_steps": 0, "env_steps": 0, "episodes_ended": 0,
              "nonfinite": 0, "seconds": 0.0, "scenarios": {}}
    rng = np.random.default_rng(seed)
    for k, name in enumerate(names):
        extra = {} if max_cycles is None else {"max_cycles": max_cycles}
        envs = FormationVectorEnv(name, num_envs=batch, **extra)
        m = envs.config.m
        expert = fe.ExpertPolicy(envs)
        obs, info = envs.reset(seed=seed + 1000 * k)
        bad = _nonfinite(obs) + _nonfinite(info)
        steps = int(np.ceil(per_scenario / (batch * m)))
        ended = 0
        t0 = time.perf_counter()
        for _ in range(steps):
            if policy == "expert":
                actions = expert.predict(obs)[0]
            else:
                actions = rng.uniform(-1, 1, envs.action_space.shape).astype(np.float32)
            obs, reward, term, trunc, info = envs.step(actions)
            bad += _nonfinite(obs) + _nonfinite(reward) + _nonfinite(info)
            ended += int(np.count_nonzero(term | trunc))
        dt = time.perf_counter() - t0
        totals["scenarios"][name] = {"env_steps": steps * batch, "episodes_ended": ended,
                                     "nonfinite": bad, "agent_steps_per_s": steps * batch * m / dt}
        totals["agent_steps"] += steps * batch * m
        totals["env_steps"] += steps * batch
        totals["episodes_ended"] += ended
        totals["nonfinite"] += bad
        totals["seconds"] += dt
    totals["agent_steps_per_s"] = totals["agent_steps"] / totals["seconds"]
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agent-steps", type=float, default=1e7, help="per policy")
    parser.add_argument("--batch", type=int, default=512)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-cycles", type=int, help="shorter episodes: more autoresets")
    parser.add_argument("--json", help="also write the tallies here")
    args = parser.parse_args()
    results = [long_run(p, args.agent_steps, args.batch, args.seed, max_cycles=args.max_cycles)
               for p in ("random", "expert")]
    for r in results:
        print(f"{r['policy']:7s} agent-steps {r['agent_steps']:>12,d}  env-steps {r['env_steps']:>10,d}"
              f"  episodes ended {r['episodes_ended']:>7,d}  non-finite values {r['nonfinite']}"
              f"  {r['agent_steps_per_s']:,.0f} agent-steps/s ({r['seconds']:.1f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
