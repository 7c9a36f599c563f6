"""PettingZoo views: :func:`parallel_env` (ParallelEnv), :func:`env` (AEC) and :func:`raw_env`."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from ..actions import ControlBuffer
from ..config import ScenarioConfig
from .displays import positional_dict
from .infos import AgentInfoReader
from .spaces import action_box, decode_actions, global_state, observation_box, state_box
from .view import RENDER_FPS, RENDER_MODES, SimView, agent_names


class FormationParallelEnv(SimView, ParallelEnv):
    """Multi-robot formation control after Egerstedt & Hu (2001), one agent per unicycle.

    ## Description

    ``m`` unicycle robots (``robot_0 ... robot_{m-1}``) should keep a formation
    around a virtual leader that moves along a path and slows down when the
    robots fall behind. Each robot has a virtual reference point that descends
    the formation constraint function ``F`` in the leader's frame (paper,
    Section II); the paper's controller (Algorithm III.1, available as
    :class:`formation_envs.ExpertPolicy`) tracks it. A learned policy replaces
    that controller: it sees its reference, neighbours and obstacles in its own
    body frame and commands its speed and turn rate. The scenario (formation,
    path, obstacles, gains, time step) comes from
    :mod:`formation_envs.scenarios`.

    ## Action Space

    ``Box(-1, 1, (2,), float32)`` per agent, mapped linearly onto the control
    limits: ``v = a[0] * v_max`` [m/s], ``omega = a[1] * omega_max`` [rad/s];
    out-of-range actions are clipped, NaN/inf actions raise ``ValueError``
    (or are zeroed and counted with ``invalid_actions="zero"``). Controls are
    held for ``dt`` and integrated exactly.

    ## Observation Space

    ``Box(low, high, (D,), float32)`` per agent, egocentric (body frame: x
    ahead, y left). The named slices are in ``env.layout.slices`` and
    ``env.layout.unpack(obs)`` returns them as arrays:

    ====================  ============  ========================================  ===========
    slice                 shape         meaning                                   units
    ====================  ============  ========================================  ===========
    ``ref_pos``           (2,)          own virtual reference, relative           m
    ``ref_vel``           (2,)          its velocity                              m/s
    ``ref_acc``           (2,)          its acceleration                          m/s²
    ``leader_pos``        (2,)          virtual leader, relative                  m
    ``neighbors``         (n_nb, 2)     other robots, relative (ring order)       m
    ``obstacles``         (n_ob, 2)     obstacle centres, relative                m
    ``obstacle_radius``   (n_ob,)       their radii (0: empty slot)               m
    ``obstacle_present``  (n_ob,)       1: real obstacle, 0: empty slot           1
    ``neighbor_present``  (n_nb,) or 0  1: real neighbour (with the mask)         1
    ``last_action``       (2,)          last applied (v, omega)                   m/s, rad/s
    ``progress``          (1,)          leader's path parameter s0 / L            1
    ====================  ============  ========================================  ===========

    Bounds: positions ±``observation.position_clip`` (20 m), velocities
    ±``velocity_clip`` (20 m/s), accelerations ±``acceleration_clip`` (200 m/s²);
    observations are clipped into the box. :meth:`state` gives the global state
    (all poses, references, leader, s0/L, obstacles) for centralised critics.

    ## Rewards

    Per robot and step, the sum of ten named, bounded terms (weights and scales in
    ``config.rewards``; the total lies in ``config.rewards.bounds()``, [-26.6, 1] with
    the defaults, for every state and action). Each term is reported as
    ``infos[agent]["reward_<term>"]``. ρ̂ = ρ_i / 0.1 m, e = sqrt(F(x - x0) / F_s)
    with F_s the value of F for the shape grown by 10 %, â the commanded action
    (normalised controls), c the clearance to the nearest obstacle surface, g the gap
    to the nearest other robot's body, d_s = 0.1 m:

    ======================  ==============================  ========  ======
    term                    value                           range     weight
    ======================  ==============================  ========  ======
    ``tracking``            -w ρ̂ / (1 + ρ̂)  (one scale)    [-w, 0]   1
    ``formation``           -w e / (1 + e)  (shared)        [-w, 0]   1
    ``progress``            +w Δℓ0 / (c0 dt)  (shared)      [0, w]    1
    ``control``             -w (â0² + â1²) / 2              [-w, 0]   0.1
    ``smoothness``          -w |â_t - â_{t-1}|² / 8         [-w, 0]   0.5
    ``obstacle_margin``     -w clip(1 - c / d_s, 0, 1)      [-w, 0]   2
    ``robot_margin``        -w clip(1 - g / d_s, 0, 1)      [-w, 0]   2
    ``obstacle_collision``  -w while c < 0                  {-w, 0}   10
    ``robot_collision``     -w while g <= 0                 {-w, 0}   10
    ``intervention``        -w min(1, |â - â_safe| / 2√2)   [-w, 0]   0
    ======================  ==============================  ========  ======

    With ``rewards.tracking_far_share`` β > 0 the tracking term puts β of its weight on
    a second, coarser scale (``tracking_far_scale``, 1 m), which keeps a slope far from
    the reference (``RewardWeights``).

    With ``safety="barrier"``, ``control`` and ``smoothness`` read the certificate's
    controls â_safe, and ``intervention`` how far it moved the commanded â (0 without
    the certificate).

    ``infos[agent]`` also carries ``rho``, ``F_refs``, ``F_robots``, ``leader_s``,
    ``path_progress``, ``clearance`` (if obstacles), ``separation`` (if m > 1),
    ``invalid_actions`` and ``refinements``, all flat numbers.

    ## Noise, disturbance and splits

    ``noise={"position": σ, "heading": σ, "speed": σ, "turn_rate": σ}`` perturbs what
    every robot measures (positions, heading) and what it executes (v, ω);
    ``disturbance=(vx, vy)`` adds a constant drift to every robot's velocity. Both are
    drawn from the env's own generator (same seed, same noise, in every view) and are
    zero by default. ``split="test"`` gives the scenario's held-out conditions (see
    :mod:`formation_envs.scenarios`).

    ## Starting State

    The scenario's ``initial_poses`` plus uniform noise (±``init_position_noise``
    per axis, ±``init_heading_noise``) drawn from the env's seeded generator;
    references start on their robots, the leader at the start of its path.

    ## Episode End

    Terminated (every agent) when the leader reaches the end of its path, or
    on any collision if ``terminate_on_collision``; truncated after
    ``max_cycles`` steps. ``agents`` becomes empty when the episode ends.

    ## Arguments

    ``parallel_env(scenario="triangle", render_mode=None, **overrides)``:
    ``scenario`` is a name from ``formation_envs.scenarios.names()`` or a
    :class:`~formation_envs.config.ScenarioConfig`; ``overrides`` are config
    fields (e.g. ``max_cycles=200``, ``gains={"gamma": 5.0}``,
    ``observation={"dtype": "float64"}``); ``render_mode`` is ``None``,
    ``"rgb_array"`` or ``"human"``.

    ## Version History

    * v1: bounded, scale-free reward (nine named terms, see Rewards); measurement and
      actuation noise, drift and the test split; flat info entries. Since then a tenth
      term, ``intervention``, with weight 0 by default (every v1 reward unchanged; one
      more info entry, ``reward_intervention``).
    * v0: initial release.
    """

    joint_observations = False

    metadata = {
        "render_modes": list(RENDER_MODES),
        "name": "formation_v1",
        "is_parallelizable": True,
        "render_fps": RENDER_FPS,
    }

    def __init__(
        self,
        scenario: str | ScenarioConfig = "triangle",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self._init_view(scenario, overrides, 1, render_mode)
        self.possible_agents = agent_names(self.config.m)
        self.agents: list[str] = []
        dtype = self.config.observation.dtype
        self.observation_spaces = {a: observation_box(self.layout, dtype) for a in self.possible_agents}
        self.action_spaces = {a: action_box() for a in self.possible_agents}
        self.state_space = state_box(self.config, dtype)
        self._init_step_helpers()

    _STEP_HELPERS = ("_read_infos", "_control_buffer", "_action_rows", "_by_agent", "_flags_by_agent")

    def _init_step_helpers(self) -> None:
        """What the step reuses: the info reader, the control buffer with a view of each
        agent's row, the dict display by agent (rebuilt after unpickling, as views and
        generated functions do not survive a pickle)."""
        self._read_infos = AgentInfoReader(self.sim, 0, self.possible_agents)
        self._control_buffer = ControlBuffer(self.config, (1, self.config.m))
        self._action_rows = tuple(zip(self.possible_agents, self._control_buffer.actions[0],
                                      strict=True))
        self._by_agent = positional_dict(self.possible_agents)
        self._flags_by_agent = {flag: dict.fromkeys(self.possible_agents, flag)
                                for flag in (False, True)}

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for name in self._STEP_HELPERS:
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._init_step_helpers()

    # -- PettingZoo API --------------------------------------------------------------------

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    @property
    def max_cycles(self) -> int:
        """Truncation length [steps] (settable)."""
        return self.sim.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self.sim.max_cycles = int(value)

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.sim.reset(seeds=None if seed is None else [seed])
        self.agents = self.possible_agents[:]
        if self._renderer is not None:
            self._renderer.restart(self.sim)
        return self._by_agent(self.sim.observe(self._obs_dtype)[0]), self._read_infos(None)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        self._gather(actions)
        sim, buffer, by_agent = self.sim, self._control_buffer, self._by_agent
        result = sim.step(buffer() if buffer.plain else decode_actions(sim, buffer.actions))
        obs = by_agent(sim.observe(self._obs_dtype)[0])
        rewards, infos = self._read_infos.rewards_and_infos(result)
        term, trunc = bool(result.terminated[0]), bool(result.truncated[0])
        flags = self._flags_by_agent  # fresh copies of {agent: False} and {agent: True}
        terminations, truncations = flags[term].copy(), flags[trunc].copy()
        if self._renderer is not None:
            self._renderer.record(sim.pose[0, :, :2])
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state ``(S,)``: poses, world references, leader, s0/L, obstacles."""
        return global_state(self.sim, self.state_space)[0]


    # -- helpers ---------------------------------------------------------------------------

    def _gather(self, actions: dict[str, Any]) -> None:
        """Write every agent's action into the control buffer's ``(1, m, 2)`` actions."""
        if type(actions) is dict and len(actions) == len(self.possible_agents):
            try:  # fast path: every agent with 2 numbers; anything else is diagnosed below
                for agent, row in self._action_rows:
                    a = actions[agent]
                    # a scalar raises TypeError and (2, k) fails to broadcast; a string of
                    # length 2 would broadcast its number
                    if len(a) != 2 or isinstance(a, (str, bytes)):
                        break
                    row[...] = a
                else:
                    return
            except (KeyError, TypeError, ValueError):
                pass
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a dict agent -> action, got {type(actions).__name__}")
        unknown = set(actions) - set(self.possible_agents)
        if unknown:
            raise ValueError(f"actions: unknown agents {sorted(unknown)}; agents are {self.agents}")
        for i, agent in enumerate(self.possible_agents):
            if agent not in actions or actions[agent] is None:
                raise ValueError(f"actions: missing action for {agent} (every live agent acts)")
            try:
                a = np.asarray(actions[agent], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"actions[{agent!r}]: expected 2 numbers, got "
                                 f"{actions[agent]!r:.60}") from exc
            if a.shape != (2,):
                raise ValueError(f"actions[{agent!r}]: expected shape (2,), got {a.shape}")
            self._control_buffer.actions[0, i] = a

    def __str__(self) -> str:
        return f"FormationParallelEnv<{self.config.name}>"


def parallel_env(
    scenario: str | ScenarioConfig = "triangle", render_mode: str | None = None, **overrides: Any
) -> FormationParallelEnv:
    """The PettingZoo ParallelEnv of a scenario (see :class:`FormationParallelEnv`)."""
    return FormationParallelEnv(scenario, render_mode=render_mode, **overrides)


def raw_env(
    scenario: str | ScenarioConfig = "triangle", render_mode: str | None = None, **overrides: Any
):
    """The AEC view without PettingZoo's order-enforcing wrapper."""
    return parallel_to_aec_wrapper(parallel_env(scenario, render_mode=render_mode, **overrides))


def env(scenario: str | ScenarioConfig = "triangle", render_mode: str | None = None, **overrides: Any):
    """The AEC view (``parallel_to_aec`` of :func:`parallel_env`)."""
    return parallel_to_aec(parallel_env(scenario, render_mode=render_mode, **overrides))
