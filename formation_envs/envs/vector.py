"""Batched Gymnasium ``VectorEnv``: ``B`` centralised envs stepped by one simulator."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..config import ScenarioConfig
from ..rewards import robot_mean
from .gym_env import NO_TIME_LIMIT, initial_poses_option, place_robots, sets_max_cycles
from .infos import AGENT_INFO_KEYS, COUNTER_KEYS, ENV_INFO_KEYS, info_arrays, reward_info_key
from .spaces import action_box, decode_actions, observation_box
from .view import RENDER_FPS, RENDER_MODES, SimView


def seed_list(seed: int | list[int | None] | None, n: int) -> list[int | None]:
    """Gymnasium's vector seeding: ``None`` -> unseeded, ``int`` -> ``seed + i``, list as is."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed: expected {n} seeds, got {len(seeds)}")
    return seeds


def _time_limit(max_episode_steps: Any) -> int | None:
    """``max_episode_steps`` validated: ``None`` or ``-1`` -> ``None``, else an integer >= 1."""
    if max_episode_steps is None or (isinstance(max_episode_steps, (int, np.integer))
                                     and max_episode_steps == -1):
        return None
    if (isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1):
        raise ValueError(f"max_episode_steps: expected an integer >= 1, -1 (no limit) or None, "
                         f"got {max_episode_steps!r}")
    return int(max_episode_steps)


class FormationVectorEnv(SimView, VectorEnv):
    """``num_envs`` copies of :class:`~formation_envs.envs.gym_env.FormationGymEnv`, batched.

    One :class:`~formation_envs.sim.FormationSim` steps every copy at once; the
    observations, rewards and infos are exactly those of ``num_envs`` single
    envs (``reset(seed=s)`` seeds copy ``i`` with ``s + i``, as Gymnasium's
    ``SyncVectorEnv`` does), without a Python loop over copies. This is what
    ``gymnasium.make_vec("FormationEnvs/<Scenario>-v1", num_envs=B)`` returns.

    Autoreset follows Gymnasium's default ``NEXT_STEP`` mode: the step after
    a copy terminates or truncates resets it (its action is ignored) and
    returns its first observation with reward 0. ``reset(options=...)`` takes
    ``reset_mask`` (a ``(B,)`` bool array: reset only those copies) and the
    single env's ``initial_poses`` (``(m, 3)``, every copy starts there; only
    when every copy is reset); any other key raises ``ValueError``. Infos are
    dicts of arrays with leading axis ``num_envs`` and a boolean ``_key`` mask
    per key, as ``SyncVectorEnv`` builds them. :meth:`render` draws copy 0.

    **Time limit.** Without ``max_episode_steps`` the copies truncate after
    ``max_cycles`` steps. With ``max_episode_steps=N`` (what ``make_vec``
    passes: the registered value unless given) the copies truncate as
    Gymnasium's ``TimeLimit`` wrapper truncates ``gymnasium.make``'s env:
    ``truncated`` once ``N`` steps have passed (``-1``: never), even on a
    step that also terminates; ``max_cycles`` then limits the episodes too only
    if it was chosen (a keyword or a config), so both constructors give
    ``min(max_cycles, N)``-step episodes. ``spec.max_episode_steps`` reads ``N``
    (``None`` for ``-1``), as ``gymnasium.make``'s ``env.spec`` does.

    Args:
        scenario: Scenario name or config.
        num_envs: Number of copies ``B``.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        max_episode_steps: Gymnasium's time limit [steps] (``None``: none besides
            ``max_cycles``; ``-1``: none at all unless ``max_cycles`` is chosen).
        **overrides: Config fields.
    """

    joint_observations = True

    metadata = {
        "render_modes": list(RENDER_MODES),
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    _spec: EnvSpec | None = None
    #: Set by ``_init_view``; here too because gymnasium 1.2's ``VectorEnv.__del__``
    #: calls ``close()`` on an env whose ``__init__`` raised before that.
    _renderer = None

    def __init__(
        self,
        scenario: str | ScenarioConfig = "triangle",
        num_envs: int = 1,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        **overrides: Any,
    ) -> None:
        limit = _time_limit(max_episode_steps)
        own_limit = max_episode_steps is None or sets_max_cycles(scenario, overrides)
        self._init_view(scenario, overrides, num_envs, render_mode)
        #: Gymnasium's ``max_episode_steps`` [steps] (``None``: no time limit besides
        #: the simulator's own ``sim.max_cycles``).
        self.max_episode_steps = limit
        if not own_limit:
            self.sim.max_cycles = NO_TIME_LIMIT
        self.num_envs = self.sim.num_envs
        m = self.config.m
        self.single_observation_space = observation_box(self.layout, self.config.observation.dtype, m)
        self.single_action_space = action_box(m)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    @property
    def spec(self) -> EnvSpec | None:
        """The env's spec (set by ``make_vec``), with ``max_episode_steps`` = the time limit."""
        return self._spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        # make_vec copies the registered spec; its max_episode_steps is made this env's
        # time limit, so that it reads as gymnasium.make's env.spec does.
        if value is not None and value.max_episode_steps != self.max_episode_steps:
            value = dataclasses.replace(value, max_episode_steps=self.max_episode_steps)
        self._spec = value

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        poses = initial_poses_option(options, self.config.m, extra=("reset_mask",))
        seeds = seed_list(seed, self.num_envs)
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask']: expected a bool array of shape "
                                 f"({self.num_envs},), got {mask.dtype} {mask.shape}")
            if mask.all():
                mask = None
            elif poses is not None:
                raise ValueError("options['initial_poses']: only with a reset of every copy "
                                 "(drop reset_mask or make it all True)")
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        if mask is not None:
            self.sim.reset(mask=mask, seeds=[s for s, k in zip(seeds, mask, strict=True) if k])
            self._autoreset[mask] = False
        else:
            self.sim.reset(seeds=seeds)
            if poses is not None:
                place_robots(self.sim, dict.fromkeys(range(self.num_envs), poses))
            self._autoreset[:] = False
        if self._renderer is not None:
            self._renderer.restart(self.sim)
        return self._observations(), self._infos(info_arrays(self.sim, None))

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions: expected shape {self.action_space.shape}, got {a.shape}")
        pending = self._autoreset.copy()
        a = a.reshape(self.num_envs, self.config.m, 2)
        if pending.any():
            a = np.where(pending[:, None, None], 0.0, a)  # ignored: these copies reset now
        result = self.sim.step(decode_actions(self.sim, a), skip_noise=pending)
        reward, term_means = result.robot_means()
        terminated, truncated = result.terminated, result.truncated  # this step's own arrays
        if self.max_episode_steps is not None:  # as TimeLimit: also on a terminating step
            truncated |= self.sim.steps >= self.max_episode_steps
        if pending.any():
            self.sim.reset(mask=pending)
            reward[pending] = 0.0
            terminated[pending] = truncated[pending] = False
            for v in term_means.values():
                v[pending] = 0.0
        self._autoreset = terminated | truncated
        if self._renderer is not None:
            if pending[0]:
                self._renderer.restart(self.sim)
            else:
                self._renderer.record(self.sim.pose[0, :, :2])
            if self.render_mode == "human":
                self.render()
        arrays = info_arrays(self.sim, result)
        arrays["rewards"] = term_means
        infos = self._infos(arrays)
        return self._observations(), reward, terminated, truncated, infos

    def render(self):
        """``(frame,)`` of copy 0 (``rgb_array``), or ``None``."""
        if self._renderer is None:
            return None
        frame = self._renderer.draw_sim(self.sim, 0)
        return None if frame is None else (frame,)

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()

    def _observations(self) -> np.ndarray:
        return self.sim.observe(self._obs_dtype).reshape(self.num_envs, -1)

    def _infos(self, arrays: dict[str, Any]) -> dict[str, Any]:
        """Vector infos shaped like ``SyncVectorEnv``'s over single envs (the arrays of
        :func:`~formation_envs.envs.infos.info_arrays` are this step's own, so they are
        handed out without another copy). Every copy has every key, so each ``_key`` mask is
        all True: one row each of a single allocation."""
        keys = [k for k in AGENT_INFO_KEYS if k in arrays]
        masks = iter(np.ones((len(keys) + len(ENV_INFO_KEYS) + len(COUNTER_KEYS)
                              + len(arrays["rewards"]), self.num_envs), dtype=bool))
        out: dict[str, Any] = {}
        for k in keys:
            out[k], out[f"_{k}"] = arrays[k], next(masks)
        for k in ENV_INFO_KEYS:
            out[k], out[f"_{k}"] = np.asarray(arrays[k], dtype=np.float64), next(masks)
        for k in COUNTER_KEYS:
            out[k], out[f"_{k}"] = np.asarray(arrays[k], dtype=np.int64), next(masks)
        for t, v in arrays["rewards"].items():
            k = reward_info_key(t)
            out[k], out[f"_{k}"] = v if v.ndim == 1 else robot_mean(v), next(masks)
        return out
