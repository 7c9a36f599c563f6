"""Native stable-baselines3 ``VecEnv``: every robot of every env is one sub-environment.

Parameter sharing made simple: with ``B`` envs of ``m`` robots the VecEnv has
``B * m`` rows, each a robot's egocentric observation, action and reward, so
one SB3 policy controls all robots. Importing this module imports
stable-baselines3 (the ``train`` extra); nothing else in the package does.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(
        "FormationSB3VecEnv needs stable-baselines3: pip install 'formation-envs[train]'"
    ) from exc

from ..config import ScenarioConfig
from .common import SimView, action_box, decode_actions, observation_box


class FormationSB3VecEnv(SimView, VecEnv):
    """``num_envs`` scenario copies as an SB3 ``VecEnv`` of ``num_envs * m`` robot rows.

    Row ``b * m + i`` is robot ``i`` of copy ``b``. Its observation is the
    robot's egocentric observation (see
    :class:`~formation_envs.envs.parallel.FormationParallelEnv`), its action the
    normalised ``(v, omega)`` in ``[-1, 1]^2`` and its reward the robot's own
    reward. All rows of a copy end together; the copy is then reset in the same
    step (SB3 convention) with ``infos[row]["terminal_observation"]`` and
    ``infos[row]["TimeLimit.truncated"]`` set.

    Seeding works both ways SB3 offers: ``seed(s)`` (applied at the next
    :meth:`reset`) and the ``seed`` argument; copy ``b`` is seeded with
    ``s + b * m``, the seed SB3 assigns to its first row.

    Args:
        scenario: Scenario name or config.
        num_envs: Number of scenario copies ``B`` (the VecEnv has ``B * m`` rows).
        render_mode: ``None`` or ``"rgb_array"`` (draws copy 0).
        seed: Optional seed for the first reset.
        **overrides: Config fields.
    """

    def __init__(
        self,
        scenario: str | ScenarioConfig = "triangle",
        num_envs: int = 1,
        render_mode: str | None = None,
        seed: int | None = None,
        **overrides: Any,
    ) -> None:
        self._init_view(scenario, overrides, num_envs, render_mode)
        self.n_copies = self.sim.num_envs
        self.n_robots = self.config.m
        self._actions: np.ndarray | None = None
        super().__init__(
            num_envs=self.n_copies * self.n_robots,
            observation_space=observation_box(self.layout, self.config.observation.dtype),
            action_space=action_box(),
        )
        if seed is not None:
            self.seed(seed)

    # -- VecEnv API ------------------------------------------------------------------------

    def _copy_seeds(self) -> list[int | None]:
        return [self._seeds[b * self.n_robots] for b in range(self.n_copies)]

    def reset(self) -> np.ndarray:
        self.sim.reset(seeds=self._copy_seeds())
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        if self._renderer is not None:
            self._renderer.restart(self.sim)
        return self._observations()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        a = np.asarray(self._actions, dtype=np.float64)
        self._actions = None
        if a.size != self.num_envs * 2:
            raise ValueError(f"actions: expected {self.num_envs} rows of 2, got shape {a.shape}")
        result = self.sim.step(decode_actions(self.sim, a.reshape(self.n_copies, self.n_robots, 2)))
        done = result.terminated | result.truncated
        obs = self._observations()
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            ended = np.flatnonzero(done)
            for b in ended:
                time_limit = bool(result.truncated[b] and not result.terminated[b])
                for i in range(self.n_robots):
                    r = b * self.n_robots + i
                    infos[r]["terminal_observation"] = obs[r].copy()
                    infos[r]["TimeLimit.truncated"] = time_limit
            self.sim.reset(mask=done)
            obs = self._observations()
        if self._renderer is not None:
            if done[0]:
                self._renderer.restart(self.sim)
            else:
                self._renderer.record(self.sim.pose[0, :, :2])
        rewards = result.reward.reshape(-1).astype(np.float32)
        return obs, rewards, np.repeat(done, self.n_robots), infos

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self._renderer is None:
            return [None]
        return [self._renderer.draw_sim(self.sim, 0)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.get_images()[0]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))

    def _observations(self) -> np.ndarray:
        return self.sim.observe(self._obs_dtype).reshape(self.num_envs, -1)
