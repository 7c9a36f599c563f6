"""The views' info dicts: flat numeric entries (one per key), the same keys in every view.

Per robot: ``rho``, ``clearance`` (with obstacles), ``separation`` (m > 1) and one
``reward_<term>`` per reward term; per env: ``F_refs``, ``F_robots``, ``leader_s``,
``path_progress``, ``invalid_actions``, ``refinements``.
"""

from __future__ import annotations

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
                path_length: np.ndarray, terms: np.ndarray, with_clearance: bool,
                with_separation: bool, robot_out: np.ndarray, env_out: np.ndarray) -> None:
    """Env ``b``'s info values: each robot's into ``robot_out (m, K)`` (``rho``, then
    ``clearance`` and ``separation`` where present, then the reward terms; ``terms
    (N_TERMS + 1, B, m)`` or empty: zeros) and the shared :data:`ENV_INFO_KEYS` into
    ``env_out (4,)``."""
    env_out[0], env_out[1] = env_d[b, ENV.f_refs], env_d[b, ENV.f_robots]
    env_out[2], env_out[3] = s0[b], min(s0[b] / path_length[b], 1.0)
    for i in range(robot_out.shape[0]):
        k = 0
        robot_out[i, k] = robot_d[b, i, ROBOT.rho]
        k += 1
        if with_clearance:
            robot_out[i, k] = min(robot_d[b, i, ROBOT.clearance], NO_OBSTACLE_CLEARANCE)
            k += 1
        if with_separation:
            robot_out[i, k] = robot_d[b, i, ROBOT.separation]
            k += 1
        for t in range(N_TERMS):
            robot_out[i, k + t] = terms[t, b, i] if terms.shape[0] > 0 else 0.0


class AgentInfoReader:
    """Every robot's :func:`agent_info` of env ``b``, read straight from the simulator by
    one compiled call and two ``tolist()`` (what the ParallelEnv's step uses; equal to
    ``agent_info(info_arrays(sim, result), b, i)`` key by key, types included).

    What stays fixed for a simulator (the keys, whether there are obstacle and neighbour
    entries, the buffers) is worked out once, here, not at every step. Each step fills one
    dict with the entries every robot shares and copies it per robot (copying a dict and
    updating existing keys costs about half of building it from its keys: no rehash, no
    resize).
    """

    def __init__(self, sim: FormationSim, b: int = 0) -> None:
        self._sim, self._b = sim, int(b)
        self._with_clearance, self._with_separation = sim.obstacles.shape[-2] > 0, sim.m > 1
        agent_keys = tuple(k for k, on in zip(AGENT_INFO_KEYS, (True, self._with_clearance,
                                                                self._with_separation),
                                              strict=True) if on)
        reward_keys = tuple(map(reward_info_key, REWARD_TERMS))
        #: Every info's keys, in order.
        self.keys: tuple[str, ...] = (*agent_keys, *ENV_INFO_KEYS, *COUNTER_KEYS, *reward_keys)
        self._robot_keys = (*agent_keys, *reward_keys)
        self._template: dict[str, float | int] = dict.fromkeys(self.keys, 0.0)
        self._robot_rows = np.empty((sim.m, len(self._robot_keys)))
        self._env_row = np.empty(len(ENV_INFO_KEYS))
        # after a reset: no refinements, and an empty table of reward terms (they read as 0)
        self._no_refinements = np.zeros(sim.num_envs, dtype=np.int64)
        self._no_terms = np.zeros((0, 1, 1), dtype=sim.dtype)

    def __call__(self, result: StepResult | None) -> list[dict[str, float | int]]:
        """The info dicts of env ``b``'s robots after ``result`` (``None``: after a reset)."""
        sim, b = self._sim, self._b
        if result is None:
            refinements, table = self._no_refinements, self._no_terms
        else:
            refinements, table = result.refinements, result.table
        _agent_rows(b, sim.robot_fields, sim.env_fields, sim.s0, sim.path_length, table,
                    self._with_clearance, self._with_separation, self._robot_rows,
                    self._env_row)
        shared = self._template.copy()
        shared.update(zip(ENV_INFO_KEYS, self._env_row.tolist(), strict=True))
        shared["invalid_actions"] = int(sim.invalid_actions[b])
        shared["refinements"] = int(refinements[b])
        keys, out = self._robot_keys, []
        for row in self._robot_rows.tolist():
            info = shared.copy()
            info.update(zip(keys, row, strict=True))
            out.append(info)
        return out


def agent_infos(sim: FormationSim, result: StepResult | None, b: int = 0
                ) -> list[dict[str, float | int]]:
    """:class:`AgentInfoReader` of ``sim`` and env ``b`` applied once to ``result``."""
    return AgentInfoReader(sim, b)(result)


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
