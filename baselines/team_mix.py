"""Training on several team sizes at once: SB3 VecEnvs of different ``m``, end to end.

One SB3 policy shared by every robot sees one observation row per robot. With the padded
layout (``observation.neighbor_mask`` with fixed ``n_neighbors`` and ``n_obstacles``) a
row has the same size for every team size, so rows of 3-robot and 9-robot teams can sit in
one batch. :class:`TeamMixVecEnv` puts the rows of several VecEnvs (one
:class:`~formation_envs.envs.sb3.FormationSB3VecEnv` per team size, each on its own
simulator) one after the other: rows ``offsets[k] ... offsets[k + 1] - 1`` are part ``k``'s.
Nothing is copied between the parts: each keeps its own state, and every call is routed to
the part that holds the row.

A training config asks for it with ``team_sizes: [3, 4, 5, 8, 9]`` (``procedural`` only:
the fixed scenarios have one team each); each size gets ``n_envs`` scenario copies. The
same mix serves ``env_variants`` (one part per variant of a scenario's config, e.g. its
obstacle moved about), where every part has the same team and layout.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from formation_envs.envs.sb3 import row_indices


def _same_box(a: Any, b: Any) -> bool:
    return (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.low, b.low)
            and np.array_equal(a.high, b.high))


class TeamMixVecEnv(VecEnv):
    """The rows of several SB3 VecEnvs as one VecEnv (row ``r`` of part ``k`` is row
    ``offsets[k] + r``).

    Seeding follows SB3: ``seed(s)`` gives row ``r`` the seed ``s + r``, so part ``k``
    sees ``s + offsets[k] + r`` for its row ``r``. Options set with ``set_options`` reach
    each part's rows. ``get_attr``, ``set_attr``, ``env_method`` and ``env_is_wrapped``
    call each part once with its rows among the indices (so ``env_method("reset")``
    resets a scenario copy once, as the part itself does) and answer in the order of the
    indices.

    Args:
        parts: The VecEnvs; every one must have the same observation and action space
            (the message says how to get one layout for every team size).
        label: The config key the parts come from (``team_sizes`` or ``env_variants``),
            named in the errors.

    Raises:
        ValueError: no parts, or parts with different spaces.
    """

    def __init__(self, parts: Sequence[VecEnv], label: str = "team_sizes") -> None:
        if not parts:
            raise ValueError(f"{label}: expected at least one VecEnv")
        first = parts[0]
        for k, part in enumerate(parts[1:], start=1):
            if not _same_box(part.observation_space, first.observation_space):
                raise ValueError(
                    f"{label}: part {k} observes {part.observation_space.shape}, part 0 "
                    f"{first.observation_space.shape}; teams of different sizes need one "
                    "layout: set observation.neighbor_mask=true, observation.n_neighbors and "
                    "observation.n_obstacles")
            if not _same_box(part.action_space, first.action_space):
                raise ValueError(f"{label}: part {k} acts in {part.action_space}, part 0 "
                                 f"in {first.action_space}")
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [p.num_envs for p in self.parts])
        self._actions: np.ndarray | None = None
        super().__init__(num_envs=int(self.offsets[-1]),
                         observation_space=first.observation_space,
                         action_space=first.action_space)

    def _slice(self, k: int) -> slice:
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    # -- VecEnv API ------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        obs = []
        for k, part in enumerate(self.parts):
            rows = self._slice(k)
            part._seeds = self._seeds[rows]
            part._options = self._options[rows]
            obs.append(part.reset())
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [info for part in self.parts for info in part.reset_infos]
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        if actions.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} rows, got shape {actions.shape}")
        for k, part in enumerate(self.parts):
            part.step_async(actions[self._slice(k)])
        results = [part.step_wait() for part in self.parts]
        obs = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return obs, rewards, dones, infos

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [image for part in self.parts for image in part.get_images()]

    # -- per-index access ------------------------------------------------------------------

    def _route(self, indices: VecEnvIndices) -> list[tuple[int, int]]:
        """``(part, row in that part)`` of each index, in order (``IndexError`` if out of
        range)."""
        out = []
        for row in row_indices(indices, self.num_envs):
            k = int(np.searchsorted(self.offsets, row, side="right")) - 1
            out.append((k, row - int(self.offsets[k])))
        return out

    def _per_part(self, indices: VecEnvIndices, call: Any) -> list[Any]:
        """``call(part, rows)`` once per part, with that part's rows in the order of
        ``indices``; the answers back in the order of ``indices``."""
        routed = self._route(indices)
        out: list[Any] = [None] * len(routed)
        for k in dict.fromkeys(k for k, _ in routed):
            where = [j for j, (kk, _) in enumerate(routed) if kk == k]
            answers = call(self.parts[k], [routed[j][1] for j in where])
            for j, answer in zip(where, answers if answers is not None else [None] * len(where),
                                 strict=True):
                out[j] = answer
        return out

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._per_part(indices, lambda part, rows: part.get_attr(attr_name, rows))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._per_part(indices, lambda part, rows: part.set_attr(attr_name, value, rows))

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        return self._per_part(indices, lambda part, rows: part.env_method(
            method_name, *method_args, indices=rows, **method_kwargs))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return self._per_part(indices, lambda part, rows: part.env_is_wrapped(wrapper_class,
                                                                              rows))
