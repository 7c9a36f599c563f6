"""The views' info dicts: flat numeric entries (one per key), the same keys in every view.

Per robot: ``rho``, ``clearance`` (with obstacles), ``separation`` (m > 1) and one
``reward_<term>`` per reward term; per env: ``F_refs``, ``F_robots``, ``leader_s``,
``path_progress``, ``invalid_actions``, ``refinements``.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..jit import kernel
from ..rewards import REWARD_TERMS, robot_mean
from ..sim import ENV, N_TERMS, ROBOT, FormationSim, StepResult

#: Per-robot info keys (each a float), besides the reward terms.
AGENT_INFO_KEYS = ("rho", "clearance", "separation")
#: ``clearance`` reported in a drawn task without obstacles (procedural) [m]: infos stay finite.
NO_OBSTACLE_CLEARANCE = 1e3
#: Per-env info keys shared by all robots (floats).
ENV_INFO_KEYS = ("F_refs", "F_robots", "leader_s", "path_progress")
#: Per-env counters (ints): non-finite action entries replaced this episode, and the
#: descent safeguard's substep doublings in the last step (-1: leader and references held).
COUNTER_KEYS = ("invalid_actions", "refinements")
#: Prefix of the flat reward-term info keys: ``info["reward_tracking"]`` etc.
REWARD_INFO_PREFIX = "reward_"


def reward_info_key(term: str) -> str:
    """The info key of a reward term: ``"tracking"`` -> ``"reward_tracking"``."""
    return REWARD_INFO_PREFIX + term


def reward_info_keys() -> tuple[str, ...]:
    """The info keys of every term in :data:`~formation_envs.rewards.REWARD_TERMS`, in order."""
    return tuple(reward_info_key(t) for t in REWARD_TERMS)


def info_arrays(sim: FormationSim, result: StepResult | None) -> dict[str, Any]:
    """Batched read-outs for infos: ``(B, m)`` or ``(B,)`` arrays and reward terms.

    Internal to the views (the infos themselves are flat, see :func:`agent_info`).
    Keys: ``rho``, ``clearance`` (if obstacles; :data:`NO_OBSTACLE_CLEARANCE` in a drawn
    task without any), ``separation`` (if m > 1),
    ``F_refs``, ``F_robots``, ``leader_s``, ``path_progress`` (s0 / L),
    ``invalid_actions``, ``refinements`` and ``rewards`` (dict term -> ``(B, m)``
    array; zeros after a reset). Every array is the caller's own (a copy or fresh), so a
    view may hand them out without copying again.
    """
    met = sim.metrics(full=False)
    out: dict[str, Any] = {k: met[k] for k in AGENT_INFO_KEYS if k in met}
    if "clearance" in out:
        out["clearance"] = np.minimum(out["clearance"], NO_OBSTACLE_CLEARANCE)
    out["F_refs"], out["F_robots"], out["leader_s"] = met["F_refs"], met["F_robots"], met["leader_s"]
    out["path_progress"] = np.minimum(sim.s0 / sim.path_length, 1.0)
    out["invalid_actions"] = sim.invalid_actions.copy()
    shape = (sim.num_envs, sim.m)
    if result is None:
        out["refinements"] = np.zeros(sim.num_envs, dtype=np.int64)
        out["rewards"] = {t: np.zeros(shape) for t in REWARD_TERMS}
    else:
        out["refinements"] = result.refinements
        out["rewards"] = result.terms
    return out


def agent_info(arrays: Mapping[str, Any], b: int, i: int) -> dict[str, float | int]:
    """The info dict of robot ``i`` of env ``b``: flat, one Python number per key.

    Flat so that clients that build specs from the first infos (TorchRL's
    ``PettingZooWrapper``) can: the keys of :data:`AGENT_INFO_KEYS` present,
    :data:`ENV_INFO_KEYS` (floats), :data:`COUNTER_KEYS` (ints) and one float
    ``reward_<term>`` per reward term (its sum is the robot's reward).
    """
    info: dict[str, float | int] = {k: float(arrays[k][b, i]) for k in AGENT_INFO_KEYS if k in arrays}
    for k in ENV_INFO_KEYS:
        info[k] = float(arrays[k][b])
    for k in COUNTER_KEYS:
        info[k] = int(arrays[k][b])
    for t, v in arrays["rewards"].items():
        info[reward_info_key(t)] = float(v[b, i])
    return info


@kernel
def _agent_rows(b: int, robot_d: np.ndarray, env_d: np.ndarray, s0: np.ndarray,
                path_length: np.ndarray, invalid: np.ndarray, refinements: np.ndarray,
                terms: np.ndarray, with_clearance: bool, with_separation: bool,
                out: np.ndarray) -> None:
    """Every robot's info values of env ``b`` into ``out (m, K)``, in :func:`agent_info`'s
    key order (the counters as floats; ``terms (N_TERMS + 1, B, m)`` or empty: zeros)."""
    for i in range(out.shape[0]):
        k = 0
        out[i, k] = robot_d[b, i, ROBOT.rho]
        k += 1
        if with_clearance:
            out[i, k] = min(robot_d[b, i, ROBOT.clearance], NO_OBSTACLE_CLEARANCE)
            k += 1
        if with_separation:
            out[i, k] = robot_d[b, i, ROBOT.separation]
            k += 1
        out[i, k], out[i, k + 1] = env_d[b, ENV.f_refs], env_d[b, ENV.f_robots]
        out[i, k + 2], out[i, k + 3] = s0[b], min(s0[b] / path_length[b], 1.0)
        out[i, k + 4], out[i, k + 5] = invalid[b], refinements[b]
        k += 6
        for t in range(N_TERMS):
            out[i, k + t] = terms[t, b, i] if terms.shape[0] > 0 else 0.0


def agent_infos(sim: FormationSim, result: StepResult | None, b: int = 0
                     ) -> list[dict[str, float | int]]:
    """:func:`agent_info` of every robot of env ``b``, read straight from the simulator by
    one compiled call and one ``tolist()`` (what the ParallelEnv's step uses; equal to
    ``agent_info(info_arrays(sim, result), b, i)`` key by key, types included)."""
    with_clearance, with_separation = sim.obstacles.shape[-2] > 0, sim.m > 1
    agent_keys = tuple(k for k, on in zip(AGENT_INFO_KEYS, (True, with_clearance,
                                                            with_separation), strict=True) if on)
    keys = _agent_info_keys(agent_keys, REWARD_TERMS)
    rows = np.empty((sim.m, len(keys)))
    if result is None:  # after a reset: no refinements, reward terms 0
        refinements, table = np.zeros(sim.num_envs, dtype=np.int64), _NO_TERMS[sim.dtype.char]
    else:
        refinements, table = result.refinements, result.table
    _agent_rows(b, sim.robot_fields, sim.env_fields, sim.s0, sim.path_length,
                sim.invalid_actions, refinements, table, with_clearance, with_separation, rows)
    counters = int(sim.invalid_actions[b]), int(refinements[b])
    out = []
    for row in rows.tolist():
        info = dict(zip(keys, row, strict=True))
        info["invalid_actions"], info["refinements"] = counters
        out.append(info)
    return out


#: No step yet (after a reset): an empty table of reward terms (they read as 0).
_NO_TERMS = {np.dtype(d).char: np.zeros((0, 1, 1), dtype=d) for d in ("float64", "float32")}


@functools.lru_cache(maxsize=64)
def _agent_info_keys(agent_keys: tuple[str, ...], terms: tuple[str, ...]) -> tuple[str, ...]:
    return (*agent_keys, *ENV_INFO_KEYS, *COUNTER_KEYS, *map(reward_info_key, terms))


def joint_info(arrays: Mapping[str, Any], b: int) -> dict[str, Any]:
    """The info dict of env ``b`` for the centralised view.

    Same keys as :func:`agent_info`; per-robot values are ``(m,)`` arrays and
    ``reward_<term>`` is the term's mean over robots (the joint reward is their sum).
    Every value is a numpy value with a ``dtype`` (``float64``/``int64`` scalars,
    ``float64`` arrays), as TorchRL's ``default_info_dict_reader`` requires.
    """
    info: dict[str, Any] = {k: np.array(arrays[k][b]) for k in AGENT_INFO_KEYS if k in arrays}
    for k in ENV_INFO_KEYS:
        info[k] = np.float64(arrays[k][b])
    for k in COUNTER_KEYS:
        info[k] = np.int64(arrays[k][b])
    for t, v in arrays["rewards"].items():
        info[reward_info_key(t)] = np.float64(robot_mean(v[b:b + 1])[0])
    return info
