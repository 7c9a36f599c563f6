"""Native stable-baselines3 ``VecEnv``: every robot of every env is one sub-environment.

Parameter sharing made simple: with ``B`` envs of ``m`` robots the VecEnv has
``B * m`` rows, each a robot's egocentric observation, action and reward, so
one SB3 policy controls all robots. Importing this module imports
stable-baselines3 (the ``train`` extra); nothing else in the package does.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, tile_images
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(
        "FormationSB3VecEnv needs stable-baselines3: pip install 'formation-envs[train]'"
    ) from exc

from .. import validation as val
from ..config import ScenarioConfig
from ..render import Renderer
from .gym_env import initial_poses_option, place_robots
from .spaces import action_box, decode_actions, observation_box
from .view import RENDER_FPS, SimView, agent_names

#: Attributes every row has, the same for all rows and fixed when the VecEnv is built.
ROW_CONSTANTS = ("config", "layout", "render_mode", "observation_space", "action_space",
                 "metadata", "spec")


def row_indices(indices: VecEnvIndices, n: int) -> list[int]:
    """SB3's ``indices`` (``None``, an int or an iterable of ints; negative ones count from
    the end) as row numbers in ``[0, n)``.

    Raises:
        TypeError: an index that is not an int.
        IndexError: an index out of range.
    """
    if indices is None:
        return list(range(n))
    items: Iterable[Any] = [indices] if isinstance(indices, (int, np.integer)) else indices
    rows = []
    for r in items:
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)):
            raise TypeError(f"indices: expected ints, got {r!r}")
        if not -n <= r < n:
            raise IndexError(f"indices: row {int(r)} out of range for {n} rows")
        rows.append(int(r) % n)
    return rows


def _same_options(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two reset-option dicts are equal (array values compared element-wise)."""
    if a.keys() != b.keys():
        return False
    return all(np.array_equal(np.asarray(a[k], dtype=object), np.asarray(b[k], dtype=object))
               for k in a)


class FormationSB3VecEnv(SimView, VecEnv):
    """``num_envs`` scenario copies as an SB3 ``VecEnv`` of ``num_envs * m`` robot rows.

    Row ``r = b * m + i`` is robot ``i`` of copy ``b``. Its observation is the
    robot's egocentric observation (see
    :class:`~formation_envs.envs.parallel.FormationParallelEnv`), its action the
    normalised ``(v, omega)`` in ``[-1, 1]^2`` and its reward the robot's own
    reward. All rows of a copy end together; the copy is then reset in the same
    step (SB3 convention) with ``infos[row]["terminal_observation"]`` and
    ``infos[row]["TimeLimit.truncated"]`` set.

    Seeding works both ways SB3 offers: ``seed(s)`` (applied at the next
    :meth:`reset`) and the ``seed`` argument; copy ``b`` is seeded with
    ``s + b * m``, the seed SB3 assigns to its first row.

    **Per-index methods.** SB3 addresses sub-environments by index (see
    ``VecEnv.get_attr`` etc., and ``DummyVecEnv``, which calls each of its
    envs). Here the sub-environment of index ``r`` is a thin view of row ``r``:
    what a one-robot env of copy ``b`` would have. Rows of one copy share one
    simulator state, so what acts on a row acts on its copy, once per copy;
    what cannot act per index raises an error naming the attribute and the
    reason, and nothing ever acts on every row unasked. Indices are those of
    SB3: ``None`` (every row), an int or an iterable of ints (negative ones
    count from the end, as list indexing does; out of range: ``IndexError``).

    * ``get_attr(name, indices)``: one value per index. Every row has
      :data:`ROW_CONSTANTS` (``config``, ``layout``, ``render_mode``, the row's
      ``observation_space`` / ``action_space``, ``metadata``, ``spec`` = None),
      ``max_cycles`` (the simulator's episode length, one for all copies),
      ``np_random`` (its copy's generator: the starts are drawn from it),
      ``agent`` (``"robot_i"``), and whatever :meth:`set_attr` stored on it.
      Anything else raises ``AttributeError`` (so ``has_attr`` answers False).
    * ``set_attr(name, value, indices)``: ``np_random`` (a
      ``numpy.random.Generator``) is installed in the copies of those rows;
      ``max_cycles`` only for every row at once (one simulator), else
      ``ValueError``; :data:`ROW_CONSTANTS` and ``agent`` raise
      ``AttributeError`` (fixed at construction); any other name is stored on
      those rows only, as ``setattr`` on a Gymnasium env would store it.
    * ``env_method(name, *args, indices, **kwargs)``: ``reset(seed=None,
      options=None)`` resets each copy of those rows once (never the whole
      VecEnv; ``seed`` seeds each such copy, as ``DummyVecEnv`` passes the same
      arguments to every env) and returns ``(row observation, {})`` per index;
      ``render()`` returns the row's copy's frame; ``close()`` only for every
      row; ``step`` raises ``ValueError`` (the rows of a copy step together: use
      :meth:`step`); a callable stored with ``set_attr`` is called; anything
      else raises ``AttributeError`` (rows are Gymnasium envs, which have no
      ``seed()`` method: use :meth:`seed` or ``env_method("reset", seed=s)``).
    * ``env_is_wrapped(cls, indices)``: ``False`` per index (rows are not
      wrapped in Gymnasium wrappers; wrap the VecEnv in ``VecMonitor``).
    * :meth:`get_images`: one image per row, the frame of copy ``b`` for each of
      its ``m`` rows (the same array; copy it before writing to it); with
      ``render_mode`` other than ``"rgb_array"``, a warning and ``None`` per
      row, as ``DummyVecEnv`` does. :meth:`render` tiles one frame per copy.
    * ``set_options(options)``: a dict (every row) or a list of one dict per row,
      kept for the next :meth:`reset` as SB3 does, which passes each copy the
      options its rows share (``{}`` or the single env's
      ``{"initial_poses": (m, 3)}``). Rows of one copy with different options
      raise ``ValueError`` at that reset: they start together. Like
      ``DummyVecEnv``, the same-step resets inside :meth:`step_wait` use no
      options.

    Args:
        scenario: Scenario name or config.
        num_envs: Number of scenario copies ``B`` (the VecEnv has ``B * m`` rows).
        render_mode: ``None`` or ``"rgb_array"`` (SB3's ``render(mode="human")``
            shows the ``rgb_array`` frames itself).
        seed: Optional seed for the first reset.
        **overrides: Config fields.
    """

    joint_observations = False

    def __init__(
        self,
        scenario: str | ScenarioConfig = "triangle",
        num_envs: int = 1,
        render_mode: str | None = None,
        seed: int | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: must be None or 'rgb_array' for the SB3 VecEnv "
                             f"(render(mode='human') shows rgb_array frames), got {render_mode!r}")
        self._init_view(scenario, overrides, num_envs, render_mode)
        self.n_copies = self.sim.num_envs
        self.n_robots = self.config.m
        self._actions: np.ndarray | None = None
        self._row_attrs: list[dict[str, Any]] = [{} for _ in range(self.n_copies * self.n_robots)]
        self._renderers: list[Renderer] = []
        if self._renderer is not None:  # one per copy: each keeps its own trails
            self._renderers = [self._renderer] + [
                Renderer(self.config, render_mode, fps=RENDER_FPS) for _ in range(self.n_copies - 1)
            ]
        super().__init__(
            num_envs=self.n_copies * self.n_robots,
            observation_space=observation_box(self.layout, self.config.observation.dtype),
            action_space=action_box(),
        )
        self.metadata["render_fps"] = RENDER_FPS
        if seed is not None:
            self.seed(seed)

    # -- VecEnv API ------------------------------------------------------------------------

    def _copy_seeds(self) -> list[int | None]:
        return [self._seeds[b * self.n_robots] for b in range(self.n_copies)]

    def _copy_options(self) -> dict[int, np.ndarray]:
        """The start poses each copy's rows ask for (validated; rows of a copy must agree)."""
        m, poses = self.n_robots, {}
        for b in range(self.n_copies):
            rows = self._options[b * m:(b + 1) * m]
            if not all(_same_options(rows[0], o) for o in rows[1:]):
                raise ValueError(
                    f"set_options: rows {b * m}..{(b + 1) * m - 1} (the robots of copy {b}) got "
                    f"different options; the robots of a copy reset together, so give them "
                    f"the same options")
            p = initial_poses_option(rows[0] or None, m)
            if p is not None:
                poses[b] = p
        return poses

    def reset(self) -> np.ndarray:
        poses = self._copy_options()
        self.sim.reset(seeds=self._copy_seeds())
        place_robots(self.sim, poses)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        for b, renderer in enumerate(self._renderers):
            renderer.restart(self.sim, b)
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
        for b, renderer in enumerate(self._renderers):
            if done[b]:
                renderer.restart(self.sim, b)
            else:
                renderer.record(self.sim.pose[b, :, :2])
        rewards = result.reward.reshape(-1).astype(np.float32)
        return obs, rewards, np.repeat(done, self.n_robots), infos

    def close(self) -> None:
        for renderer in self._renderers:
            renderer.close()

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Options for the next :meth:`reset`: a dict for every row, or one dict per row."""
        if isinstance(options, list):
            if len(options) != self.num_envs:
                raise ValueError(f"options: expected one dict per row ({self.num_envs}), "
                                 f"got {len(options)}")
            if not all(isinstance(o, dict) for o in options):
                raise ValueError("options: expected a list of dicts")
        elif options is not None and not isinstance(options, dict):
            raise ValueError(f"options: expected None, a dict or a list of dicts, got "
                             f"{type(options).__name__}")
        super().set_options(options)

    def _copy_frames(self) -> list[np.ndarray]:
        return [r.draw_sim(self.sim, b) for b, r in enumerate(self._renderers)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but this method assumes it "
                          f"is `rgb_array` to obtain images.", stacklevel=2)
            return [None] * self.num_envs
        frames = self._copy_frames()
        return [frames[r // self.n_robots] for r in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The copies' frames tiled into one image (SB3's ``render``, one tile per copy)."""
        if self.render_mode == "rgb_array" and mode in (None, "rgb_array"):
            return tile_images(self._copy_frames())
        return super().render(mode)  # SB3's warnings; an OpenCV window for mode="human"

    # -- per-index access ------------------------------------------------------------------

    def _rows(self, indices: VecEnvIndices) -> list[int]:
        return row_indices(indices, self.num_envs)

    def _copies(self, rows: Sequence[int]) -> list[int]:
        """The copies holding ``rows``, each once, in order of first appearance."""
        return list(dict.fromkeys(r // self.n_robots for r in rows))

    def _row_value(self, name: str, r: int) -> Any:
        if name in self._row_attrs[r]:
            return self._row_attrs[r][name]
        if name == "spec":  # rows are not made by gymnasium.make
            return None
        if name in ROW_CONSTANTS:  # the VecEnv's spaces are those of one row
            return getattr(self, name)
        if name == "max_cycles":
            return self.sim.max_cycles
        if name == "np_random":
            return self.sim.rngs[r // self.n_robots]
        if name == "agent":
            return agent_names(self.n_robots)[r % self.n_robots]
        raise AttributeError(
            f"get_attr: rows of FormationSB3VecEnv have no attribute {name!r} (a row has "
            f"{', '.join((*ROW_CONSTANTS, 'max_cycles', 'np_random', 'agent'))} and what "
            f"set_attr stored; the VecEnv's own attributes are venv.<name>)")

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """One value of ``attr_name`` per index (see the class docstring)."""
        return [self._row_value(attr_name, r) for r in self._rows(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` on the rows ``indices`` (see the class docstring)."""
        rows = self._rows(indices)
        if attr_name in (*ROW_CONSTANTS, "agent"):
            raise AttributeError(f"set_attr: {attr_name!r} is fixed when the VecEnv is built "
                                 f"(build a new FormationSB3VecEnv to change it)")
        if attr_name == "max_cycles":
            if sorted(set(rows)) != list(range(self.num_envs)):
                raise ValueError("set_attr: 'max_cycles' is one value for every copy (they share "
                                 "one simulator); set it for every row (indices=None)")
            self.sim.max_cycles = val.integer("max_cycles", value, low=1)
        elif attr_name == "np_random":
            if not isinstance(value, np.random.Generator):
                raise ValueError(f"set_attr: 'np_random' must be a numpy.random.Generator, got "
                                 f"{type(value).__name__}")
            for b in self._copies(rows):
                self.sim.rngs[b] = value
        else:
            for r in rows:
                self._row_attrs[r][attr_name] = value

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call ``method_name`` of the rows ``indices`` (see the class docstring)."""
        rows = self._rows(indices)
        if method_name == "reset":
            return self._reset_rows(rows, *method_args, **method_kwargs)
        if method_name == "render":
            if method_args or method_kwargs:
                raise TypeError("env_method('render'): takes no arguments")
            if self.render_mode is None:
                return [None] * len(rows)
            frames = {b: self._renderers[b].draw_sim(self.sim, b) for b in self._copies(rows)}
            return [frames[r // self.n_robots] for r in rows]
        if method_name == "close":
            if sorted(set(rows)) != list(range(self.num_envs)):
                raise ValueError("env_method('close'): the copies share one simulator; close "
                                 "every row (indices=None) or the VecEnv")
            self.close()
            return [None] * len(rows)
        if method_name == "step":
            raise ValueError("env_method('step'): the rows of a copy step together; use "
                             "venv.step(actions) with an action for every row")
        if all(method_name in self._row_attrs[r] for r in rows):
            return [self._row_attrs[r][method_name](*method_args, **method_kwargs) for r in rows]
        raise AttributeError(
            f"env_method: rows of FormationSB3VecEnv have no method {method_name!r} (a row has "
            f"reset, render and close; rows are Gymnasium envs, which have no seed(): use "
            f"venv.seed(s) or env_method('reset', seed=s, indices=...))")

    def _reset_rows(self, rows: list[int], seed: int | None = None,
                    options: dict[str, Any] | None = None) -> list[tuple[np.ndarray, dict]]:
        """``reset`` of the copies holding ``rows``, once each; ``(row obs, {})`` per row."""
        copies = self._copies(rows)
        poses = initial_poses_option(options, self.n_robots)
        if poses is not None and len(copies) != self.n_copies:
            raise ValueError("env_method('reset'): options['initial_poses'] only when every "
                             "copy is reset (indices=None), or use set_options() and reset()")
        mask = np.zeros(self.n_copies, dtype=bool)
        mask[copies] = True
        self.sim.reset(mask=mask, seeds=[seed] * int(mask.sum()))
        if poses is not None:
            place_robots(self.sim, dict.fromkeys(copies, poses))
        for b in copies:
            if self._renderers:
                self._renderers[b].restart(self.sim, b)
        obs = self._observations()
        return [(obs[r], {}) for r in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """``False`` per index: rows are not wrapped in Gymnasium wrappers."""
        return [False] * len(self._rows(indices))

    def _observations(self) -> np.ndarray:
        return self.sim.observe(self._obs_dtype).reshape(self.num_envs, -1)
