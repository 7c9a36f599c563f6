"""One-call closed loop: :func:`simulate` and the :class:`Trajectory` it returns."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import scenarios
from .actors import actor_controls, as_actor
from .atomic import TRAJECTORY_FORMAT, load_npz, save_npz_atomic
from .config import ScenarioConfig, with_overrides
from .dynamics import saturate
from .sim import FormationSim, make_sim
from .validation import integer

#: Array names shared by trajectories, ``--save-trajectories`` files and docs.
TRAJECTORY_ARRAYS: tuple[str, ...] = (
    "t", "poses", "refs", "leader", "leader_s", "rho", "F_refs", "F_robots", "grad_norm",
    "controls", "heading_error", "clearance", "separation", "rewards",
)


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
        save_npz_atomic(path, {**self.arrays(), "scenario": np.array(self.config.name)},
                        TRAJECTORY_FORMAT)


def load_trajectory_arrays(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a trajectory file written by :meth:`Trajectory.save`.

    Raises:
        ValueError: the file is missing, corrupt, truncated, not a trajectory file, or
            from an incompatible format version (the message says which).
    """
    return load_npz(path, TRAJECTORY_FORMAT, "trajectory")


#: ``hook(sim, obs, controls, active)``, called before every step (e.g. to collect data).
StepHook = Callable[[FormationSim, np.ndarray, np.ndarray, np.ndarray], None]
#: Read-outs of :meth:`FormationSim.metrics` recorded at every sample (when defined).
METRIC_ARRAYS = ("leader_s", "rho", "F_refs", "F_robots", "grad_norm", "heading_error",
                 "clearance", "separation")


@dataclass
class Recording:
    """``N`` episodes recorded together by :func:`record_episodes`.

    Attributes:
        config: The scenario.
        seeds: The episodes' seeds.
        arrays: ``name -> (N, T_max, ...)`` arrays named as :data:`TRAJECTORY_ARRAYS`
            (``clearance``/``separation`` only when defined), NaN after each episode's end.
        lengths: ``(N,)`` samples per episode (steps + 1).
        terminated_at: ``(N,)`` sample index of termination, ``-1`` if none.
        refinements: ``(N,)`` steps in which the descent safeguard refined the RK4 step.
        obstacles: ``(K, 3)`` obstacles (procedural scenario: ``(N, K, 3)``, padded).
        tasks: Each episode's task when the simulator draws one per episode (the
            ``procedural`` scenario), else ``None``.
    """

    config: ScenarioConfig
    seeds: list[int | None]
    arrays: dict[str, np.ndarray]
    lengths: np.ndarray
    terminated_at: np.ndarray
    refinements: np.ndarray
    obstacles: np.ndarray
    tasks: list[ScenarioConfig] | None = None

    def trajectory(self, k: int) -> Trajectory:
        """Episode ``k`` as a :class:`Trajectory`."""
        t = int(self.lengths[k])
        arrays = {name: (self.arrays[name][k, :t] if name in self.arrays else None)
                  for name in TRAJECTORY_ARRAYS}
        term = int(self.terminated_at[k])
        config = self.config if self.tasks is None else self.tasks[k]
        obstacles = (self.obstacles.copy() if self.tasks is None
                     else np.asarray(config.obstacles, dtype=np.float64).reshape(-1, 3))
        return Trajectory(**arrays, obstacles=obstacles,
                          terminated_at=None if term < 0 else term,
                          refinements=int(self.refinements[k]), config=config)


def record_episodes(
    config: ScenarioConfig,
    actor: Any,
    seeds: list[int | None],
    steps: int | None = None,
    hook: StepHook | None = None,
) -> Recording:
    """The rollout loop: run and record ``len(seeds)`` episodes in one batched simulator.

    Episode ``k`` is seeded ``seeds[k]``. At sample ``j`` the recorder stores the
    state after ``j`` steps, ``controls[j]`` = the saturated controls applied from
    sample ``j`` (for the last sample: what the policy would apply there) and
    ``rewards[j]`` = the reward received on arriving at sample ``j`` (row 0 is 0).

    Args:
        config: The scenario.
        actor: The policy: any actor of :mod:`formation_envs.actors` (``predict``, and
            ``reset(seeds)`` if it keeps per-episode state); its physical controls come
            from :func:`~formation_envs.actors.actor_controls` on the float64 observations.
        seeds: One seed (or ``None``: fresh entropy) per episode.
        steps: ``None``: each episode runs until it terminates (leader at the end of
            its path) or truncates (``max_cycles``), and is then frozen until all have
            ended. A number: exactly that many steps for every episode (the leader
            waits at the end of its path).
        hook: Optional ``hook(sim, obs, controls, active)`` before every step.
    """
    n, m = len(seeds), config.m
    sim = make_sim(config, num_envs=n)
    sim.reset(seeds=list(seeds))
    if hasattr(actor, "reset"):
        actor.reset(list(seeds))  # per-episode state, e.g. a random policy's generators
    limit = config.max_cycles if steps is None else int(steps)
    probe = sim.metrics()
    shapes: dict[str, tuple[int, ...]] = {
        "t": (), "poses": (m, 3), "refs": (m, 2), "leader": (2,), "controls": (m, 2),
        "rewards": (m,),
    }
    shapes.update({k: probe[k].shape[1:] for k in METRIC_ARRAYS if k in probe})
    buf = {k: np.empty((n, limit + 1, *shape)) for k, shape in shapes.items()}
    lengths = np.zeros(n, dtype=np.int64)
    terminated_at = np.full(n, -1, dtype=np.int64)
    refinements = np.zeros(n, dtype=np.int64)
    active = np.ones(n, dtype=bool)
    ended = np.zeros(n, dtype=bool)  # the episode's last sample is the one about to be recorded
    reward = np.zeros((n, m))
    k = 0
    while True:
        obs = sim.observe()
        controls = sim.check_controls(actor_controls(actor, obs, config))
        if hook is not None:
            hook(sim, obs, controls, active)
        met = sim.metrics()
        buf["t"][:, k] = k * config.dt
        buf["poses"][:, k] = sim.pose
        buf["refs"][:, k] = sim.refs_world
        buf["leader"][:, k] = sim.leader_xy
        buf["controls"][:, k] = saturate(controls, config.v_max, config.omega_max, config.wheel_limit,
                                           config.half_base)
        buf["rewards"][:, k] = reward
        for key in METRIC_ARRAYS:
            if key in buf:
                buf[key][:, k] = met[key]
        if k >= limit:
            ended[:] = True
        lengths[active] = k + 1
        active &= ~ended
        if not active.any():
            break
        controls[~active] = 0.0
        result = sim.step(controls)
        # what the step commanded: saturated, and filtered by the barrier certificate when on
        buf["controls"][active, k] = sim.controls[active]
        reward = result.reward
        refinements += (result.refinements != 0) & active
        k += 1
        newly = active & result.terminated & (terminated_at < 0)
        terminated_at[newly] = k
        if steps is None:
            ended |= active & (result.terminated | result.truncated)
    t_max = int(lengths.max())
    arrays = {}
    for key, a in buf.items():
        a = a[:, :t_max].copy()  # a copy: a view would keep the whole buffer alive
        for i in range(n):
            a[i, lengths[i]:] = np.nan
        arrays[key] = a
    return Recording(config, list(seeds), arrays, lengths, terminated_at, refinements,
                     sim.obstacles.astype(np.float64),
                     None if sim.tasks is None else list(sim.tasks))


def simulate(
    config: ScenarioConfig | str,
    policy: Any = "expert",
    steps: int | None = None,
    seed: int | None = 0,
    **overrides: Any,
) -> Trajectory:
    """Run one closed-loop episode and record it (through :func:`record_episodes`).

    Args:
        config: A :class:`ScenarioConfig` or a scenario name.
        policy: ``"expert"`` (Algorithm III.1 in physical units, exact even with
            unlimited controls), ``"random"`` (episode seeded ``s`` draws from
            ``default_rng(s + actors.RANDOM_SEED_OFFSET)``) / ``"zero"``, an actor of
            :mod:`formation_envs.actors`, an object with SB3's ``predict`` over
            per-robot rows ``(m, D)`` returning normalised actions ``(m, 2)``, or a
            callable ``obs (m, D) -> normalised actions (m, 2)``
            (:func:`~formation_envs.actors.as_actor`).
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
    if steps is not None:
        steps = integer("steps", steps, low=0)
    return record_episodes(config, as_actor(policy, config), [seed], steps=steps).trajectory(0)
