"""The one rollout loop every policy is evaluated with.

:func:`run_episodes` runs ``N`` episodes batched in one
:class:`~formation_envs.sim.FormationSim` (episode ``k`` seeded ``seed + k``,
exactly like ``formation_envs.simulate(config, seed=seed + k)``), asks an
:mod:`formation_envs.actors` actor for controls at every step, and records
every episode with the arrays and conventions of :func:`formation_envs.simulate`:
sample ``k`` holds the state after ``k`` steps, ``controls[k]`` the saturated
controls applied from sample ``k`` (the last row: what the policy would apply at
the final state), ``rewards[k]`` the reward received on arriving at sample ``k``
(row 0 is 0). Episodes that have ended are frozen (their rows are no longer
recorded and their controls are zero) until every episode has ended.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from formation_envs.actors import Actor
from formation_envs.atomic import ROLLOUT_FORMAT, load_npz, save_npz_atomic
from formation_envs.config import ScenarioConfig
from formation_envs.metrics import episode_metrics
from formation_envs.rollout import (
    TRAJECTORY_ARRAYS,
    Recording,
    StepHook,
    record_episodes,
)
from formation_envs.validation import integer

from .overrides import from_json_safe, json_safe, make_config
from .stats import aggregate


@dataclass
class Rollout(Recording):
    """``N`` recorded episodes of one scenario (a
    :class:`formation_envs.rollout.Recording` with metrics and file I/O).

    Attributes:
        config: The scenario.
        seeds: ``(N,)`` episode seeds.
        arrays: ``name -> (N, T_max, ...)`` arrays of :data:`TRAJECTORY_ARRAYS`
            (``clearance`` / ``separation`` only when defined), NaN after each
            episode's last sample.
        lengths: ``(N,)`` samples per episode (``steps + 1``).
        terminated_at: ``(N,)`` sample index of termination, ``-1`` if truncated.
        refinements: ``(N,)`` steps in which the descent safeguard refined the step.
        obstacles: ``(K, 3)`` obstacles.
    """

    def __len__(self) -> int:
        return len(self.seeds)

    def episode(self, k: int) -> dict[str, np.ndarray]:
        """Episode ``k``'s arrays, cut to its length."""
        t = int(self.lengths[k])
        return {name: a[k, :t] for name, a in self.arrays.items()}

    def metrics(self) -> list[dict[str, float | int | None]]:
        """Per-episode metrics (see :data:`formation_envs.metrics.METRICS_DOC`), with the seed."""
        out = []
        for k in range(len(self)):
            term = int(self.terminated_at[k])
            config = self.config if self.tasks is None else self.tasks[k]  # procedural: its task
            met = episode_metrics(self.episode(k), config, None if term < 0 else term)
            out.append({"seed": int(self.seeds[k]), **met})
        return out

    def aggregate(self) -> dict[str, dict]:
        """Aggregated metrics (:func:`baselines.stats.aggregate`)."""
        return aggregate(self.metrics())

    def save(self, path: str | os.PathLike[str], overrides: Mapping[str, Any] | None = None,
             extra: Mapping[str, Any] | None = None) -> None:
        """Write every episode to ``path`` (``.npz``, atomically).

        The file holds the :data:`TRAJECTORY_ARRAYS` with a leading episode axis
        ``(N, T_max, ...)``, NaN-padded after each episode's end, plus
        ``lengths``, ``seeds``, ``terminated_at`` (-1: not terminated),
        ``obstacles``, ``scenario`` and ``overrides`` (JSON), tagged
        :data:`formation_envs.atomic.ROLLOUT_FORMAT`,
        so :func:`load_rollout` can rebuild it.
        """
        save_npz_atomic(path, {
            **self.arrays,
            "lengths": self.lengths,
            "seeds": self.seeds,
            "terminated_at": self.terminated_at,
            "refinements": self.refinements,
            "obstacles": self.obstacles,
            "scenario": np.array(self.config.name),
            "overrides": np.array(json.dumps(json_safe(dict(overrides or {})))),
            "metadata": np.array(json.dumps(json_safe(dict(extra or {})))),
        }, ROLLOUT_FORMAT)


def load_rollout(path: str | os.PathLike[str]) -> Rollout:
    """Read a file written by :meth:`Rollout.save` (the scenario is rebuilt from its name
    and overrides).

    Raises:
        ValueError: not such a file.
    """
    files = load_npz(path, ROLLOUT_FORMAT, "trajectories")
    if "lengths" not in files or "scenario" not in files:
        raise ValueError(f"trajectories: {os.fspath(path)!r} is not a baselines trajectory file")
    overrides = from_json_safe(json.loads(str(files["overrides"])))
    config = make_config(str(files["scenario"]), overrides)
    return Rollout(
        config=config,
        seeds=files["seeds"],
        arrays={k: files[k] for k in TRAJECTORY_ARRAYS if k in files},
        lengths=files["lengths"],
        terminated_at=files["terminated_at"],
        refinements=files["refinements"],
        obstacles=files["obstacles"],
    )


def _run_batch(config: ScenarioConfig, actor: Actor, seeds: Sequence[int],
               hook: StepHook | None) -> Rollout:
    """One batch of episodes in one simulator, through the package's rollout loop."""
    rec = record_episodes(config, actor, [int(s) for s in seeds], hook=hook)
    return Rollout(**{**vars(rec), "seeds": np.asarray(rec.seeds, dtype=np.int64)})


def concatenate(parts: Sequence[Rollout]) -> Rollout:
    """Join rollouts of the same scenario along the episode axis (NaN-padding lengths)."""
    if len(parts) == 1:
        return parts[0]
    t_max = max(int(p.lengths.max()) for p in parts)
    arrays = {}
    for key in parts[0].arrays:
        padded = []
        for p in parts:
            a = p.arrays[key]
            pad = np.full((a.shape[0], t_max - a.shape[1], *a.shape[2:]), np.nan)
            padded.append(np.concatenate([a, pad], axis=1))
        arrays[key] = np.concatenate(padded, axis=0)
    cat = np.concatenate
    drawn = parts[0].tasks is not None  # procedural: one task (and obstacle set) per episode
    k_max = max(p.obstacles.shape[-2] for p in parts)
    obstacles = (cat([np.pad(p.obstacles, ((0, 0), (0, k_max - p.obstacles.shape[1]), (0, 0)),
                             constant_values=0.0) for p in parts]) if drawn
                 else parts[0].obstacles)
    return Rollout(parts[0].config, cat([p.seeds for p in parts]), arrays,
                   cat([p.lengths for p in parts]), cat([p.terminated_at for p in parts]),
                   cat([p.refinements for p in parts]), obstacles,
                   [t for p in parts for t in p.tasks] if drawn else None)


def run_episodes(
    config: ScenarioConfig,
    actor: Actor,
    episodes: int,
    seed: int = 0,
    batch_size: int = 256,
    hook: StepHook | None = None,
) -> Rollout:
    """Run and record ``episodes`` episodes, ``batch_size`` at a time in one simulator.

    Each episode runs until the leader reaches the end of its path (terminated)
    or ``config.max_cycles`` steps (truncated), as in :func:`formation_envs.simulate`.

    Args:
        config: The scenario.
        actor: The policy (an actor of :mod:`formation_envs.actors`).
        episodes: Number of episodes ``N``.
        seed: Seed of episode 0; episode ``k`` is seeded ``seed + k``.
        batch_size: Episodes simulated together (memory grows with
            ``batch_size * max_cycles * m``).
        hook: Optional ``hook(sim, obs, controls, active)`` called before every
            step (e.g. to collect a dataset).

    Returns:
        The recorded episodes.
    """
    episodes = integer("episodes", episodes, low=1)
    seed = integer("seed", seed, low=0)
    batch_size = integer("batch_size", batch_size, low=1)
    parts = []
    for start in range(0, int(episodes), int(batch_size)):
        seeds = list(range(seed + start, seed + min(int(episodes), start + int(batch_size))))
        parts.append(_run_batch(config, actor, seeds, hook))
    return concatenate(parts)
