"""One-call closed loop: :func:`simulate` and the :class:`Trajectory` it returns."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import scenarios
from .config import ScenarioConfig, with_overrides
from .dynamics import saturate
from .sim import FormationSim

#: Array names shared by trajectories, ``--save-trajectories`` files and docs.
TRAJECTORY_ARRAYS: tuple[str, ...] = (
    "t", "poses", "refs", "leader", "leader_s", "rho", "F_refs", "F_robots", "grad_norm",
    "controls", "heading_error", "clearance", "separation", "rewards",
)
TRAJECTORY_FORMAT_VERSION = 1
#: ``simulate(policy="random", seed=s)`` draws its actions from ``default_rng(s + offset)``.
RANDOM_POLICY_SEED_OFFSET = 1_000_003


@dataclass
class Trajectory:
    """A simulated episode, sampled at every step (``T = steps + 1`` samples).

    Attributes:
        t: ``(T,)`` time [s].
        poses: ``(T, m, 3)`` robot poses (x [m], y [m], phi [rad]).
        refs: ``(T, m, 2)`` virtual references, world frame [m].
        leader: ``(T, 2)`` virtual leader position [m].
        leader_s: ``(T,)`` leader path parameter :math:`s_0`.
        rho: ``(T, m)`` tracking errors :math:`\\rho_i` [m].
        F_refs: ``(T,)`` :math:`F(\\tilde x_d)` of the references.
        F_robots: ``(T,)`` :math:`F(x - x_0)` of the robots.
        grad_norm: ``(T,)`` :math:`\\lVert\\nabla F(\\tilde x_d)\\rVert`.
        controls: ``(T, m, 2)`` (v [m/s], omega [rad/s]) applied from sample k to
            k + 1, computed from the state at sample k (the last row is what the
            policy would apply at the final state).
        heading_error: ``(T, m)`` bearing to the reference minus heading [rad].
        clearance: ``(T, m)`` clearance to the nearest obstacle [m], or ``None``.
        separation: ``(T, m)`` distance to the nearest other robot [m], or ``None``.
        rewards: ``(T, m)`` reward received on arriving at sample k (row 0 is 0).
        obstacles: ``(K, 3)`` obstacles (x, y, radius) [m].
        terminated_at: Index of the first sample at which the episode terminated
            (leader at the path's end), or ``None``.
        refinements: Steps in which the descent safeguard refined the RK4 step.
        config: The scenario.
    """

    t: np.ndarray
    poses: np.ndarray
    refs: np.ndarray
    leader: np.ndarray
    leader_s: np.ndarray
    rho: np.ndarray
    F_refs: np.ndarray
    F_robots: np.ndarray
    grad_norm: np.ndarray
    controls: np.ndarray
    heading_error: np.ndarray
    clearance: np.ndarray | None
    separation: np.ndarray | None
    rewards: np.ndarray
    obstacles: np.ndarray
    terminated_at: int | None
    refinements: int
    config: ScenarioConfig = field(repr=False)

    @property
    def dt(self) -> float:
        return self.config.dt

    def __len__(self) -> int:
        return self.t.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        """The defined arrays by name (the names of :data:`TRAJECTORY_ARRAYS`)."""
        out = {k: getattr(self, k) for k in TRAJECTORY_ARRAYS if getattr(self, k) is not None}
        out["obstacles"] = self.obstacles
        return out

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the arrays to a ``.npz`` file atomically (temp file, then rename)."""
        save_npz_atomic(path, {
            **self.arrays(),
            "format_version": np.array(TRAJECTORY_FORMAT_VERSION),
            "scenario": np.array(self.config.name),
        })


def save_npz_atomic(path: str | os.PathLike[str], arrays: dict[str, np.ndarray]) -> None:
    """``np.savez_compressed`` into a temp file beside ``path``, then ``os.replace``."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp.npz")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_trajectory_arrays(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a trajectory file written by :meth:`Trajectory.save` (or ``--save-trajectories``).

    Raises:
        ValueError: the file is missing, corrupt, truncated, not a trajectory file, or
            from an incompatible format version (the message says which).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"trajectory file {path!r}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile.BadZipFile, EOFError, OSError, ValueError, ...
        raise ValueError(
            f"trajectory file {path!r}: corrupt or truncated ({type(exc).__name__}: {exc})"
        ) from exc
    version = arrays.get("format_version")
    if version is None:
        raise ValueError(f"trajectory file {path!r}: not a formation-envs trajectory file")
    if int(version) != TRAJECTORY_FORMAT_VERSION:
        raise ValueError(
            f"trajectory file {path!r}: format version {int(version)} is not supported "
            f"(this formation-envs reads version {TRAJECTORY_FORMAT_VERSION})"
        )
    return arrays


PolicyFn = Callable[[np.ndarray], np.ndarray]


def _physical_policy(policy: Any, sim: FormationSim, rng: np.random.Generator) -> PolicyFn:
    """Turn ``policy`` into ``obs (1, m, D) -> controls (1, m, 2)`` in physical units."""
    if isinstance(policy, str):
        if policy == "expert":
            return sim.expert
        if policy == "zero":
            return lambda obs: np.zeros((*obs.shape[:-1], 2))
        if policy == "random":
            scale = sim.config.action_scale
            return lambda obs: rng.uniform(-1.0, 1.0, size=(*obs.shape[:-1], 2)) * scale
        raise ValueError(
            f"policy: expected 'expert', 'random', 'zero', an object with predict() or a "
            f"callable, got {policy!r}"
        )
    scale = sim.config.action_scale
    if hasattr(policy, "predict"):
        def fn(obs: np.ndarray) -> np.ndarray:
            action, _ = policy.predict(obs[0].astype(sim.config.observation.dtype),
                                       deterministic=True)
            return np.clip(np.asarray(action, dtype=np.float64).reshape((*obs.shape[:-1], 2)),
                           -1.0, 1.0) * scale
        return fn
    if callable(policy):
        def call(obs: np.ndarray) -> np.ndarray:
            action = np.asarray(policy(obs[0]), dtype=np.float64)
            return np.clip(action.reshape((*obs.shape[:-1], 2)), -1.0, 1.0) * scale
        return call
    raise ValueError(f"policy: unsupported policy {policy!r}")


def simulate(
    config: ScenarioConfig | str,
    policy: Any = "expert",
    steps: int | None = None,
    seed: int | None = 0,
    **overrides: Any,
) -> Trajectory:
    """Run one closed-loop episode and record it.

    Args:
        config: A :class:`ScenarioConfig` or a scenario name.
        policy: ``"expert"`` (Algorithm III.1 in physical units, exact even with
            unlimited controls), ``"random"`` / ``"zero"``, an object with an SB3
            ``predict(obs, deterministic=True)`` returning normalised actions
            ``(m, 2)``, or a callable ``obs (m, D) -> normalised actions (m, 2)``.
        steps: Number of steps. ``None`` runs until the leader reaches the end of
            its path or ``max_cycles`` steps. With a number, exactly that many
            steps are run (the leader waits at the end of its path).
        seed: Seed of the start-pose noise (and of the random policy).
        **overrides: Config overrides, as for :func:`formation_envs.scenarios.get`.

    Returns:
        The recorded :class:`Trajectory`.
    """
    if isinstance(config, str):
        config = scenarios.get(config, **overrides)
    elif overrides:
        config = with_overrides(config, **overrides)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer))
                              or steps < 0):
        raise ValueError(f"steps: expected a non-negative integer or None, got {steps!r}")
    sim = FormationSim(config, num_envs=1, seed=seed)
    rng = np.random.default_rng(None if seed is None else seed + RANDOM_POLICY_SEED_OFFSET)
    act = _physical_policy(policy, sim, rng)
    limit = config.max_cycles if steps is None else int(steps)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in TRAJECTORY_ARRAYS}
    terminated_at = None
    refinements = 0
    reward = np.zeros(config.m)

    def record(t: float, controls: np.ndarray) -> None:
        met = sim.metrics()
        rec["t"].append(np.array(t))
        rec["poses"].append(sim.pose[0].copy())
        rec["refs"].append(sim.refs_world[0].copy())
        rec["leader"].append(sim.leader_xy[0].copy())
        rec["controls"].append(controls[0].copy())
        rec["rewards"].append(reward.copy())
        for key in ("leader_s", "rho", "F_refs", "F_robots", "grad_norm", "heading_error",
                    "clearance", "separation"):
            if key in met:
                rec[key].append(np.array(met[key][0], copy=True))

    k = 0
    while True:
        controls = sim.check_controls(act(sim.observe()))
        record(k * config.dt, saturate(controls, config.v_max, config.omega_max))
        if k >= limit or (steps is None and terminated_at is not None):
            break
        result = sim.step(controls)
        reward = result.reward[0]
        refinements += int(result.refinements[0] != 0)
        k += 1
        if terminated_at is None and result.terminated[0]:
            terminated_at = k
    arrays = {key: (np.stack(vals) if vals else None) for key, vals in rec.items()}
    return Trajectory(
        **arrays,
        obstacles=sim.obstacles.copy(),
        terminated_at=terminated_at,
        refinements=refinements,
        config=config,
    )
