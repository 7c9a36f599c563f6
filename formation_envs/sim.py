"""The batched closed-loop simulator: one implementation behind every environment view.

:class:`FormationSim` holds ``B`` independent copies of a scenario as arrays
with a leading batch axis (poses ``(B, m, 3)``, references ``(B, m, 2)``, leader
parameter ``(B,)``, ...) and advances them together: exact unicycle arcs under
zero-order-hold controls (:mod:`~formation_envs.dynamics`), RK4 leader and
reference dynamics (:mod:`~formation_envs.coordination`), then observations,
rewards and episode flags. Any subset of the batch can be reset by mask, each
index with its own random generator, so a batch of ``B`` equals ``B`` single
simulators seeded alike. No Python loop runs over envs or robots in
:meth:`FormationSim.step`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import ScenarioConfig
from .coordination import Coordination, Rates, RobotMotion
from .dynamics import as_complex, as_real, saturate, unit, wrap_angle
from .expert import ExpertParams, expert_controls
from .observations import Geometry, GeometryKernel, ObservationLayout, observe
from .rewards import effort_scale, reward_terms


@dataclass
class Derived:
    """Quantities derived from the current state (cached after every step/reset)."""

    rates: Rates
    heading: np.ndarray  # (B, m) complex unit headings e^{i phi}
    ref_vel: np.ndarray  # (B, m, 2) world velocity of each reference [m/s]
    ref_acc: np.ndarray  # (B, m, 2) world acceleration [m/s^2]
    geometry: Geometry
    F_robots: np.ndarray  # (B,) F(x - x0)

    def put(self, idx: np.ndarray, other: Derived) -> None:
        """Overwrite the envs ``idx`` with ``other`` (in place)."""
        self.rates.put(idx, other.rates)
        self.geometry.put(idx, other.geometry)
        for k in ("heading", "ref_vel", "ref_acc", "F_robots"):
            getattr(self, k)[idx] = getattr(other, k)


@dataclass
class StepResult:
    """What one batched step produced.

    Attributes:
        reward: ``(B, m)`` total reward per robot.
        terms: Reward terms by name, each ``(B, m)``.
        terminated: ``(B,)`` episode ended (leader at the path's end, or a
            collision when ``terminate_on_collision``).
        truncated: ``(B,)`` time limit ``max_cycles`` reached (and not terminated).
        refinements: ``(B,)`` substep doublings used by the descent safeguard
            (``-1``: leader and references held).
    """

    reward: np.ndarray
    terms: dict[str, np.ndarray]
    terminated: np.ndarray
    truncated: np.ndarray
    refinements: np.ndarray


class FormationSim:
    """``B`` copies of one scenario, stepped together.

    Args:
        config: The validated scenario.
        num_envs: Batch size ``B``.
        seed: Seed of env 0; env ``i`` is seeded ``seed + i`` (``None``: fresh entropy).

    Attributes:
        pose: ``(B, m, 3)`` robot poses (x [m], y [m], phi [rad] in ``[-pi, pi)``).
        xt: ``(B, m, 2)`` virtual references in the leader frame [m].
        s0: ``(B,)`` leader path parameter.
        arc: ``(B,)`` distance the leader has travelled along its path [m].
        controls: ``(B, m, 2)`` controls commanded over the last step, after saturation
            (v [m/s], omega [rad/s]): what the robots observe as their last action.
        applied: ``(B, m, 2)`` controls the robots actually executed over the last step:
            ``controls`` plus actuation noise (equal without ``noise.speed/turn_rate``).
        measurement_noise: ``(B, m, 3)`` the current measurement errors of every robot's
            position [m] and heading [rad] (zeros without ``noise.position/heading``).
        steps: ``(B,)`` steps since the last reset.
        invalid_actions: ``(B,)`` non-finite action entries replaced this episode
            (``invalid_actions="zero"`` only).
    """

    def __init__(self, config: ScenarioConfig, num_envs: int = 1, seed: int | None = None):
        if not isinstance(config, ScenarioConfig):
            raise ValueError("config: expected a ScenarioConfig (see formation_envs.scenarios.get)")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        self.config = config
        self.num_envs = b = int(num_envs)
        self.m = m = config.m
        self.dtype = dt = np.dtype(config.precision)
        self.coordination = Coordination(config.path, config.formation, config.gains, dt)
        self.layout = ObservationLayout.from_config(config)
        self.expert_params = ExpertParams.from_config(config)
        self.obstacles = np.asarray(config.obstacles, dtype=dt).reshape(-1, 3)
        self.initial_poses = np.asarray(config.initial_poses, dtype=np.float64)
        self._geometry = GeometryKernel(m, self.obstacles, config.robot_radius)
        self.effort_scale = effort_scale(config).astype(dt)
        self.pose = np.zeros((b, m, 3), dtype=dt)
        self.xt = np.zeros((b, m, 2), dtype=dt)
        self.s0 = np.zeros(b, dtype=dt)
        self.arc = np.zeros(b, dtype=dt)
        self.controls = np.zeros((b, m, 2), dtype=dt)
        self.applied = np.zeros((b, m, 2), dtype=dt)
        self.previous_controls = np.zeros((b, m, 2), dtype=dt)
        self.measurement_noise = np.zeros((b, m, 3), dtype=dt)
        nc = config.noise
        #: Per-robot noise standard deviations: measured x, y, heading; applied v, omega.
        self._noise_sigma = np.array([nc.position, nc.position, nc.heading, nc.speed,
                                      nc.turn_rate])
        self._noisy = bool(np.any(self._noise_sigma > 0))
        drift = np.asarray(config.disturbance, dtype=dt)
        self._drift = drift if np.any(drift != 0) else None
        #: F of the shape grown by ``rewards.formation_scale``: formation error 1 (reward).
        self.formation_unit = max(config.formation.scaled_value(config.rewards.formation_scale),
                                  1e-12)
        self.steps = np.zeros(b, dtype=np.int64)
        self.invalid_actions = np.zeros(b, dtype=np.int64)
        #: Episode length before truncation [steps] (starts at ``config.max_cycles``).
        self.max_cycles = config.max_cycles
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(b)]
        self.derived: Derived
        self.reset(seeds=None if seed is None else [seed + i for i in range(b)])

    # -- reset -----------------------------------------------------------------------------

    def seed(self, seeds: Sequence[int | None], idx: np.ndarray | None = None) -> None:
        """Reseed the generators of envs ``idx`` (default: all) with ``seeds``."""
        idx = np.arange(self.num_envs) if idx is None else np.asarray(idx)
        if len(seeds) != len(idx):
            raise ValueError(f"seeds: expected {len(idx)} seeds, got {len(seeds)}")
        for i, s in zip(idx, seeds, strict=False):
            if s is not None:
                if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
                    raise ValueError(f"seed: expected a non-negative integer or None, got {s!r}")
                self._rngs[int(i)] = np.random.default_rng(int(s))

    def reset(
        self, mask: np.ndarray | None = None, seeds: Sequence[int | None] | None = None
    ) -> None:
        """Start new episodes in the envs selected by ``mask`` (``(B,)`` bool; default all).

        Each selected env draws its start from its own generator: positions
        ``initial_poses + U(-n_p, n_p)`` per axis, headings ``+ U(-n_h, n_h)``;
        its references start on the robots (``rho = 0``) and its leader at ``s0 = 0``.

        Args:
            mask: Which envs to reset.
            seeds: Optional seeds, one per selected env (``None`` entries keep the
                env's generator running).
        """
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        if seeds is not None:
            self.seed(seeds, idx)
        if idx.size == 0:
            return
        cfg = self.config
        noise = np.zeros((idx.size, self.m, 3))
        if cfg.init_position_noise > 0 or cfg.init_heading_noise > 0:
            bound = np.array([cfg.init_position_noise] * 2 + [cfg.init_heading_noise])
            for row, i in enumerate(idx):
                noise[row] = self._rngs[int(i)].uniform(-1.0, 1.0, size=(self.m, 3)) * bound
        pose = (self.initial_poses + noise).astype(self.dtype)
        pose[..., 2] = wrap_angle(pose[..., 2])
        s0 = np.zeros(idx.size, dtype=self.dtype)
        p0 = self.coordination.path.evaluate(s0, order=0)[0]
        self.pose[idx] = pose
        self.xt[idx] = pose[..., :2] - p0[:, None, :]
        self.s0[idx] = 0.0
        self.arc[idx] = 0.0
        self.controls[idx] = 0.0
        self.applied[idx] = 0.0
        self.previous_controls[idx] = 0.0
        self.measurement_noise[idx] = 0.0
        if self._noisy and self.config.noise.measurement:
            self._draw_noise(idx, columns=3)
        self.steps[idx] = 0
        self.invalid_actions[idx] = 0
        rates = self.coordination.rates(s0, self.xt[idx], pose[..., :2], order=2)
        derived = self._derive(rates, pose, self.xt[idx], unit(pose[..., 2]),
                               self.applied[idx])
        if idx.size == self.num_envs:
            self.derived = derived
        else:
            self.derived.put(idx, derived)

    def set_state(
        self,
        pose: np.ndarray,
        xt: np.ndarray,
        s0: np.ndarray,
        controls: np.ndarray | None = None,
    ) -> None:
        """Place every env in a given state (for tests, oracles and analysis).

        Derived quantities (rates, reference velocity and acceleration, geometry) are
        recomputed; the step counter and the leader's travelled distance restart at 0.

        Args:
            pose: ``(B, m, 3)`` robot poses (x [m], y [m], phi [rad]).
            xt: ``(B, m, 2)`` references in the leader frame [m].
            s0: ``(B,)`` leader path parameters (in ``[0, L]``).
            controls: ``(B, m, 2)`` controls of the last step (v [m/s], omega [rad/s]),
                used by the reference acceleration; default zeros.
        """
        b, m = self.num_envs, self.m
        arrays = {
            "pose": (pose, (b, m, 3)), "xt": (xt, (b, m, 2)), "s0": (s0, (b,)),
            "controls": (np.zeros((b, m, 2)) if controls is None else controls, (b, m, 2)),
        }
        checked = {}
        for name, (value, shape) in arrays.items():
            a = np.asarray(value, dtype=self.dtype)
            if a.shape != shape or not np.isfinite(a).all():
                raise ValueError(f"{name}: expected a finite array of shape {shape}, got "
                                 f"{a.shape}")
            checked[name] = a
        s0 = checked["s0"]
        if np.any(s0 < 0) or np.any(s0 > self.coordination.length):
            raise ValueError(f"s0: must lie in [0, L = {self.coordination.length:g}]")
        pose = checked["pose"].copy()
        pose[..., 2] = wrap_angle(pose[..., 2])
        self.pose, self.xt, self.s0 = pose, checked["xt"].copy(), s0.copy()
        self.controls = checked["controls"].copy()
        self.applied = self.controls.copy()
        self.previous_controls = np.zeros_like(self.controls)
        self.arc = np.zeros(b, dtype=self.dtype)
        self.steps = np.zeros(b, dtype=np.int64)
        rates = self.coordination.rates(self.s0, self.xt, pose[..., :2], order=2)
        self.derived = self._derive(rates, pose, self.xt, unit(pose[..., 2]), self.controls)

    def _derive(
        self, rates: Rates, pose: np.ndarray, xt: np.ndarray, heading: np.ndarray,
        controls: np.ndarray,
    ) -> Derived:
        robot_vel = as_real(heading * controls[..., 0])
        if self._drift is not None:
            robot_vel = robot_vel + self._drift
        ref_vel, ref_acc = self.coordination.reference_kinematics(rates, xt, robot_vel)
        geometry = self._geometry(pose[..., :2])
        rel = as_real(as_complex(pose[..., :2]) - as_complex(rates.p0)[:, None])
        F_robots = self.config.formation.value(rel)
        return Derived(rates, heading, ref_vel, ref_acc, geometry, F_robots)

    # -- step ------------------------------------------------------------------------------

    def check_controls(self, controls: np.ndarray) -> np.ndarray:
        """Validate a ``(B, m, 2)`` control array; handle non-finite entries per config.

        Raises:
            ValueError: wrong shape, or NaN/inf with ``invalid_actions="raise"``.
        """
        try:
            u = np.asarray(controls, dtype=self.dtype)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"controls: expected a numeric array, got {controls!r:.80}") from exc
        want = (self.num_envs, self.m, 2)
        if u.shape != want:
            raise ValueError(f"controls: expected shape {want}, got {u.shape}")
        finite = np.isfinite(u)
        if not finite.all():
            if self.config.invalid_actions == "raise":
                b, i, k = np.argwhere(~finite)[0]
                raise ValueError(
                    f"action: non-finite value {u[b, i, k]} for robot_{i} (env {b}, "
                    f"component {'v' if k == 0 else 'omega'}); set invalid_actions='zero' "
                    "to replace such entries by 0 instead"
                )
            self.invalid_actions += (~finite).sum(axis=(1, 2))
            u = np.where(finite, u, 0.0)
        return u

    def _draw_noise(self, idx: np.ndarray, columns: int = 5) -> np.ndarray:
        """Draw standard-normal noise ``(len(idx), m, 5)`` times the σ's from each env's own
        generator (``columns = 3``: measurement noise only, at reset) and store the
        measurement part. Returns the scaled draws."""
        out = np.zeros((idx.size, self.m, 5))
        sigma = self._noise_sigma[:columns]
        for row, i in enumerate(idx):
            out[row, :, :columns] = self._rngs[int(i)].standard_normal((self.m, columns)) * sigma
        self.measurement_noise[idx] = out[..., :3]
        return out

    def step(self, controls: np.ndarray, skip_noise: np.ndarray | None = None) -> StepResult:
        """Advance every env by one step of ``dt`` with zero-order-hold controls.

        Args:
            controls: ``(B, m, 2)`` physical controls (v [m/s], omega [rad/s]);
                they are saturated to the control limits.
            skip_noise: ``(B,)`` bool, envs that are reset right after this step (a
                vector env's autoreset): they draw no noise, so their generators stay
                in step with a single env's.
        """
        cfg = self.config
        u = saturate(self.check_controls(controls), cfg.v_max, cfg.omega_max)
        applied = u
        if self._noisy:
            idx = (np.arange(self.num_envs) if skip_noise is None
                   else np.flatnonzero(~np.asarray(skip_noise, dtype=bool)))
            draws = self._draw_noise(idx)
            if cfg.noise.actuation:
                applied = u.copy()
                applied[idx] += draws[..., 3:].astype(self.dtype)
        with np.errstate(over="ignore", invalid="ignore"):  # checked once, below
            result = self._advance(u, applied)
        self._check_finite(result.reward)
        return result

    def _advance(self, u: np.ndarray, applied: np.ndarray) -> StepResult:
        cfg = self.config
        d = self.derived
        motion = RobotMotion(self.pose[..., :2], d.heading, applied, cfg.dt, self._drift)
        arc_before = self.arc
        s0, arc, xt, rates, arcs, refinements = self.coordination.integrate(
            self.s0, self.arc, self.xt, d.rates, motion, cfg.substeps
        )
        pose = np.empty_like(self.pose)
        pose[..., :2] = arcs.positions[-1]
        pose[..., 2] = wrap_angle(self.pose[..., 2] + applied[..., 1] * cfg.dt)
        self.previous_controls = self.controls
        self.pose, self.xt, self.s0, self.arc, self.controls = pose, xt, s0, arc, u
        self.applied = applied
        self.steps = self.steps + 1
        self.derived = d = self._derive(rates, pose, xt, arcs.end_heading, applied)

        obstacle_gap = d.geometry.min_clearance if self.obstacles.shape[0] else None
        robot_gap = d.geometry.min_separation - 2.0 * cfg.robot_radius if self.m > 1 else None
        terms = reward_terms(
            cfg.rewards,
            rho=rates.rho,
            formation_error=np.sqrt(np.maximum(d.F_robots, 0.0) * (1.0 / self.formation_unit)),
            progress=(arc - arc_before) / (cfg.gains.c0 * cfg.dt),
            controls=u / self.effort_scale,
            previous_controls=self.previous_controls / self.effort_scale,
            obstacle_gap=obstacle_gap,
            robot_gap=robot_gap,
        )
        reward = sum(terms.values())
        terminated = s0 >= self.coordination.length
        if cfg.terminate_on_collision:
            for gap in (obstacle_gap, robot_gap):
                if gap is not None:
                    terminated = terminated | (gap < 0.0).any(axis=1)
        truncated = (self.steps >= self.max_cycles) & ~terminated
        return StepResult(reward, terms, terminated, truncated, refinements)

    def _check_finite(self, reward: np.ndarray) -> None:
        """Refuse to go on from a non-finite state (instead of spreading NaN/inf)."""
        # fast path: a whole-array sum is finite iff every entry is (barring overflow of
        # the sum itself, which then takes the exact path below)
        if np.isfinite(self.pose.sum() + self.xt.sum() + reward.sum()):
            return
        ok = (np.isfinite(self.pose).all(axis=(1, 2)) & np.isfinite(self.xt).all(axis=(1, 2))
              & np.isfinite(reward).all(axis=1))
        if ok.all():
            return
        b = int(np.flatnonzero(~ok)[0])
        raise FloatingPointError(
            f"env {b}: the state overflowed (poses, references or rewards are no longer finite; "
            "reset the env). Controls are probably unbounded: set finite v_max/omega_max or "
            "smaller gains."
        )

    # -- read-outs -------------------------------------------------------------------------

    def observe(self, dtype: np.dtype | str = np.float64) -> np.ndarray:
        """``(B, m, D)`` observations of the current state (layout: :attr:`layout`).

        Args:
            dtype: Returned dtype (float64 by default; the env views ask for the
                config's ``observation.dtype``).
        """
        d = self.derived
        xy, heading, ref_delta, geometry = self.pose[..., :2], d.heading, d.rates.delta, d.geometry
        if self._noisy and self.config.noise.measurement:
            # every relative vector from measured positions, rotated by the measured heading
            n = self.measurement_noise.astype(self.dtype)
            xy = xy + n[..., :2]
            heading = unit(self.pose[..., 2] + n[..., 2])
            ref_delta = ref_delta - n[..., :2]
            geometry = self._geometry(xy)
        return observe(
            self.config,
            self.layout,
            heading=heading,
            last_controls=self.controls,
            s0=self.s0,
            leader_rel=as_real(as_complex(d.rates.p0)[:, None] - as_complex(xy)),
            ref_delta=ref_delta,
            ref_vel=d.ref_vel,
            ref_acc=d.ref_acc,
            geometry=geometry,
            obstacles=self.obstacles,
            dtype=dtype,
        )

    def expert(self, observations: np.ndarray | None = None) -> np.ndarray:
        """Algorithm III.1 controls ``(B, m, 2)`` [m/s, rad/s] from the observations."""
        obs = self.observe() if observations is None else observations
        return expert_controls(self.layout.unpack(obs), self.expert_params)

    @property
    def leader_xy(self) -> np.ndarray:
        """``(B, 2)`` leader positions [m]."""
        return self.derived.rates.p0

    @property
    def refs_world(self) -> np.ndarray:
        """``(B, m, 2)`` virtual references in the world frame [m]."""
        return self.derived.rates.p0[:, None, :] + self.xt

    def metrics(self, full: bool = True) -> dict[str, np.ndarray]:
        """Per-env read-outs of the current state.

        Returns a dict with ``rho (B, m)`` [m], ``F_refs (B,)``, ``F_robots (B,)``,
        ``leader_s (B,)``, when defined ``clearance (B, m)`` (nearest obstacle
        surface minus robot radius [m]) and ``separation (B, m)`` (distance to the
        nearest other robot [m]), and with ``full`` also ``grad_norm (B,)`` and
        ``heading_error (B, m)`` [rad] (bearing of the reference minus heading, wrapped).
        """
        d = self.derived
        r = d.rates
        out = {"rho": r.rho, "F_refs": r.F, "F_robots": d.F_robots, "leader_s": self.s0}
        if self.obstacles.shape[0]:
            out["clearance"] = d.geometry.min_clearance
        if self.m > 1:
            out["separation"] = d.geometry.min_separation
        if full:
            out["grad_norm"] = np.sqrt((r.grad * r.grad).reshape(self.num_envs, -1).sum(axis=1))
            bearing = np.angle(as_complex(r.delta))
            out["heading_error"] = wrap_angle(bearing - self.pose[..., 2])
        return out

    @property
    def rngs(self) -> list[np.random.Generator]:
        """The per-env generators the reset noise is drawn from (env ``i``: ``rngs[i]``).

        The list itself, not a copy: ``sim.rngs[i] = generator`` makes env ``i`` draw
        its next starts from ``generator`` (the Gymnasium view installs its ``np_random``).
        """
        return self._rngs


def make_sim(
    config: ScenarioConfig, num_envs: int = 1, seed: int | None = None
) -> FormationSim:
    """The simulator of ``config``: a :class:`FormationSim`, or for a procedural config
    (``config.procedural`` set) a :class:`~formation_envs.procedural.ProceduralSim`,
    which draws a new task for every env at every reset. Every view builds its
    simulator here."""
    if getattr(config, "procedural", None) is not None:
        from .procedural import ProceduralSim

        return ProceduralSim(config, num_envs=num_envs, seed=seed)
    return FormationSim(config, num_envs=num_envs, seed=seed)
