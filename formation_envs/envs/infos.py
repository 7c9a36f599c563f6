"""The views' info dicts: flat numeric entries (one per key), the same keys in every view.

Per robot: ``rho``, ``clearance`` (with obstacles), ``separation`` (m > 1) and one
``reward_<term>`` per reward term; per env: ``F_refs``, ``F_robots``, ``leader_s``,
``path_progress``, ``invalid_actions``, ``refinements``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..jit import kernel
from ..rewards import REWARD_TERMS, robot_mean
from ..sim import ENV, N_TERMS, ROBOT, FormationSim, StepResult
from .displays import column_dict, nested_dict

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
                path_length: np.ndarray, invalid_actions: np.ndarray, terms: np.ndarray,
                refinements: np.ndarray, with_clearance: bool, with_separation: bool,
                out: np.ndarray) -> tuple[int, int]:
    """Env ``b``'s float info values, one row per robot into ``out (m, K + 1)`` in the
    order of the info keys without the counters: ``rho``, then ``clearance`` and
    ``separation`` where present, then the shared :data:`ENV_INFO_KEYS`, then the
    reward terms (``terms (N_TERMS + 1, B, m)``, or empty: zeros); the last column is
    the robot's reward (the table's last row). Returns the counters
    (``invalid_actions[b]``, ``refinements[b]``)."""
    f_refs, f_robots = env_d[b, ENV.f_refs], env_d[b, ENV.f_robots]
    leader_s, progress = s0[b], min(s0[b] / path_length[b], 1.0)
    have_terms = terms.shape[0] > 0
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
        out[i, k], out[i, k + 1], out[i, k + 2], out[i, k + 3] = f_refs, f_robots, leader_s, progress
        k += 4
        for t in range(N_TERMS + 1):
            out[i, k + t] = terms[t, b, i] if have_terms else 0.0
    return invalid_actions[b], refinements[b]


class AgentInfoReader:
    """Every robot's :func:`agent_info` of env ``b``, read straight from the simulator by
    one compiled call and one ``tolist()`` (what the ParallelEnv's step uses; equal to
    ``agent_info(info_arrays(sim, result), b, i)`` key by key, types included), and
    from the same rows the robots' rewards.

    What stays fixed for a simulator (the keys, whether there are obstacle and neighbour
    entries, the buffer, the dict displays of :mod:`~formation_envs.envs.displays`) is
    worked out once, here, not at every step.
    """

    def __init__(self, sim: FormationSim, b: int = 0, agents: Sequence[Any] | None = None) -> None:
        self._sim, self._b = sim, int(b)
        #: The keys of the returned dicts (default ``0 ... m-1``).
        self.agents: tuple[Any, ...] = tuple(range(sim.m)) if agents is None else tuple(agents)
        if len(self.agents) != sim.m:
            raise ValueError(f"agents: expected {sim.m} names, got {len(self.agents)}")
        self._with_clearance, self._with_separation = sim.obstacles.shape[-2] > 0, sim.m > 1
        agent_keys = tuple(k for k, on in zip(AGENT_INFO_KEYS, (True, self._with_clearance,
                                                                self._with_separation),
                                              strict=True) if on)
        reward_keys = tuple(map(reward_info_key, REWARD_TERMS))
        #: Every info's keys, in order.
        self.keys: tuple[str, ...] = (*agent_keys, *ENV_INFO_KEYS, *COUNTER_KEYS, *reward_keys)
        n_floats = len(self.keys) - len(COUNTER_KEYS)
        self._rows = np.empty((sim.m, n_floats + 1))  # the info's floats, then the reward
        self._infos = nested_dict(self.agents, self.keys, COUNTER_KEYS)
        self._rewards = column_dict(self.agents, n_floats)
        # the simulator's arrays the rows read (it updates them in place, never replaces them)
        self._state = (sim.robot_fields, sim.env_fields, sim.s0, sim.path_length,
                       sim.invalid_actions)
        # after a reset: no refinements, and an empty table of reward terms (they read as 0)
        self._no_refinements = np.zeros(sim.num_envs, dtype=np.int64)
        self._no_terms = np.zeros((0, 1, 1), dtype=sim.dtype)

    def __reduce__(self) -> tuple:
        return type(self), (self._sim, self._b, self.agents)  # the displays are regenerated

    def __call__(self, result: StepResult | None) -> dict[Any, dict[str, float | int]]:
        """The info dicts of env ``b``'s robots after ``result`` (``None``: after a reset),
        by agent."""
        return self.rewards_and_infos(result)[1]

    def rewards_and_infos(self, result: StepResult | None) -> tuple[
            dict[Any, float], dict[Any, dict[str, float | int]]]:
        """The rewards of env ``b``'s robots (``result.reward[b]``; zeros after a reset,
        ``result=None``) and their info dicts, by agent."""
        if result is None:
            table, refinements = self._no_terms, self._no_refinements
        else:
            table, refinements = result.table, result.refinements
        counters = _agent_rows(self._b, *self._state, table, refinements, self._with_clearance,
                               self._with_separation, self._rows)
        rows = self._rows.tolist()
        return self._rewards(rows), self._infos(rows, *counters)


def agent_infos(sim: FormationSim, result: StepResult | None, b: int = 0
                ) -> list[dict[str, float | int]]:
    """:class:`AgentInfoReader` of ``sim`` and env ``b`` applied once to ``result``: the
    robots' info dicts in robot order."""
    return list(AgentInfoReader(sim, b)(result).values())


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
