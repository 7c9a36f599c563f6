r"""Actors: everything that picks the robots' controls, behind one protocol.

Every actor here — the paper's expert, a random or a zero policy, a loaded model —
has SB3's ``predict(observation, state=None, episode_start=None, deterministic=True)
-> (action, state)`` (:class:`Actor`, as SB3's ``PolicyPredictor``), over per-robot
observations with any leading batch shape ``(..., D)`` and normalised actions
``(..., 2)`` in :math:`[-1, 1]`. The map between normalised actions and physical
controls is written once, here:

.. math::

    v = \operatorname{clip}(a_0, -1, 1)\,v_{max}, \qquad
    \omega = \operatorname{clip}(a_1, -1, 1)\,\omega_{max}

(:func:`to_controls`; :func:`to_actions` is its inverse on the box). With
``action_mode="residual"`` (:class:`~formation_envs.config.ScenarioConfig`) the action
is instead a bounded correction of Algorithm III.1's controls
:math:`u_{III.1}(o)`, computed from the robot's own (measured) observation :math:`o`:

.. math::

    u = \operatorname{sat}\big(u_{III.1}(o) + \beta\,\operatorname{clip}(a, -1, 1)
        \odot (v_{max}, \omega_{max})\big),

so :math:`a = 0` is the paper's controller and :math:`\beta` (``residual_scale``)
bounds how far a learned policy may move away from it. An actor that
computes physical controls itself (the expert, which stays exact with unlimited
limits) also has ``controls(observation)``; :func:`actor_controls` is the one
adapter from any actor to the simulator's physical controls, used by the rollout
loop and the environment views. The simulator knows nothing of controllers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .config import ScenarioConfig
from .dynamics import clip
from .expert import ExpertParams, expert_controls
from .jit import kernel
from .observations import ObservationLayout

#: A random policy's episode seeded ``s`` draws from ``default_rng(s + RANDOM_SEED_OFFSET)``
#: (an offset keeps its stream apart from the env's own generator seeded ``s``).
RANDOM_SEED_OFFSET = 1_000_003


@runtime_checkable
class Actor(Protocol):
    """SB3's ``predict`` protocol: normalised actions for observations."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """``(actions, state)`` for observations ``(..., D)`` (actions ``(..., 2)``)."""


class _Mapping:
    """What the action mapping of one config needs, computed once per config."""

    __slots__ = ("beta", "config", "layout", "params", "residual", "scale")

    def __init__(self, config: ScenarioConfig) -> None:
        self.config = config  # keeps the id used as the cache key alive
        self.scale = config.action_scale
        self.residual = config.action_mode == "residual"
        self.beta = config.residual_scale
        self.layout = ObservationLayout.from_config(config) if self.residual else None
        self.params = ExpertParams.from_config(config) if self.residual else None


_MAPPINGS: dict[int, _Mapping] = {}


@kernel
def _scale_actions(a: np.ndarray, v_max: float, omega_max: float, out: np.ndarray) -> int:
    """``out = clip(a, -1, 1) * (v_max, omega_max)`` for ``a (N, 2)``, non-finite entries
    copied unchanged; returns how many there were."""
    bad = 0
    for n in range(a.shape[0]):
        for c in range(2):
            x = a[n, c]
            if math.isfinite(x):
                out[n, c] = clip(x, 1.0) * (v_max if c == 0 else omega_max)
            else:
                out[n, c] = x
                bad += 1
    return bad


def _mapping(config: ScenarioConfig) -> _Mapping:
    got = _MAPPINGS.get(id(config))
    if got is None or got.config is not config:
        if len(_MAPPINGS) > 256:
            _MAPPINGS.clear()
        got = _MAPPINGS[id(config)] = _Mapping(config)
    return got


def to_controls(actions: np.ndarray, config: ScenarioConfig,
                observations: np.ndarray | None = None) -> np.ndarray:
    """Physical controls (v [m/s], omega [rad/s]) ``(..., 2)`` of normalised actions
    ``(..., 2)``: clipped to ``[-1, 1]``, times ``(v_max, omega_max)``; with
    ``config.action_mode="residual"`` that is a correction, scaled by ``residual_scale``,
    added to Algorithm III.1's controls for ``observations`` and saturated (module
    docstring). Non-finite entries stay non-finite (the simulator refuses them, or
    zeroes and counts them).

    Args:
        actions: ``(..., 2)`` normalised actions.
        config: The scenario (limits, action mode).
        observations: ``(..., D)`` the robots' raw (unnormalised) observations, with the
            same leading shape; needed by the residual mode only.

    Raises:
        ValueError: non-numeric actions, unlimited control limits, or a residual mode
            without observations.
    """
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action: expected numeric actions, got {actions!r:.80}") from exc
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"action: expected a last axis of 2 (v, omega), got shape {a.shape}")
    mp = _mapping(config)
    a = np.ascontiguousarray(a)
    out = np.empty(a.shape)
    bad = _scale_actions(a.reshape(-1, 2), mp.scale[0], mp.scale[1], out.reshape(-1, 2))
    if mp.residual:
        if observations is None:
            raise ValueError("observations: action_mode='residual' needs the robots' "
                             "observations to compute Algorithm III.1's controls")
        obs = np.asarray(observations, dtype=np.float64)
        if obs.shape[:-1] != a.shape[:-1]:
            raise ValueError(f"observations: expected a leading shape {a.shape[:-1]} like the "
                             f"actions', got {obs.shape}")
        base = expert_controls(mp.layout.unpack(obs), mp.params)
        out = np.clip(base + mp.beta * out, -mp.scale, mp.scale)
        if bad:  # NaN/inf stay non-finite: the simulator refuses them, or zeroes and counts them
            nonfinite = ~np.isfinite(a)
            out[nonfinite] = a[nonfinite]
    return out


def to_actions(controls: np.ndarray, config: ScenarioConfig) -> np.ndarray:
    """Normalised actions ``(..., 2)`` of physical controls: ``u / (v_max, omega_max)``,
    clipped to ``[-1, 1]`` (the inverse of :func:`to_controls` inside the limits, in the
    direct action mode)."""
    return np.clip(np.asarray(controls, dtype=np.float64) / _mapping(config).scale, -1.0, 1.0)


def actor_controls(actor: Any, observations: np.ndarray, config: ScenarioConfig) -> np.ndarray:
    """Physical controls ``(N, m, 2)`` of any actor for per-robot observations ``(N, m, D)``.

    An actor with ``controls(observations)`` gives physical controls directly (the
    expert: exact, also with unlimited limits); any other is asked for normalised
    actions through ``predict`` and mapped with :func:`to_controls`.
    """
    if hasattr(actor, "controls"):
        return np.asarray(actor.controls(observations), dtype=np.float64)
    action, _ = actor.predict(observations, deterministic=True)
    return to_controls(np.asarray(action).reshape(*observations.shape[:-1], 2), config,
                       observations)


def _describe_view(env: Any) -> tuple[ScenarioConfig, bool, Any]:
    """``(config, joint, normalizer)`` of any environment view (wrapped or not)."""
    from .envs.gym_env import FormationGymEnv
    from .envs.parallel import FormationParallelEnv
    from .envs.vector import FormationVectorEnv
    from .sim import FormationSim

    if isinstance(env, ScenarioConfig):
        return env, False, None
    if isinstance(env, FormationSim):
        return env.config, False, None  # a simulator: per-robot observations
    normalizer = None
    probe = env
    while probe is not None:  # SB3 VecEnvWrapper chain: find a VecNormalize
        if normalizer is None and hasattr(probe, "unnormalize_obs") and hasattr(probe, "obs_rms"):
            normalizer = probe
        probe = getattr(probe, "venv", None)
    base = getattr(env, "unwrapped", env)
    if isinstance(base, (FormationGymEnv, FormationVectorEnv)):
        return base.config, True, normalizer
    if isinstance(base, FormationParallelEnv):
        return base.config, False, normalizer
    config = getattr(base, "config", None)
    if isinstance(config, ScenarioConfig):  # FormationSB3VecEnv (imported only with SB3)
        return config, False, normalizer
    raise ValueError(
        f"env: expected a formation_envs environment (ParallelEnv, Gymnasium env, vector env, "
        f"SB3 VecEnv) or a ScenarioConfig, got {type(env).__name__}"
    )


class ExpertPolicy:
    """Algorithm III.1 (with obstacle avoidance) as a policy over observations.

    Built from any view — :func:`formation_envs.parallel_env`, a
    ``gymnasium.make`` env, a vector env, the SB3 VecEnv (also behind
    ``VecNormalize``, whose observations it unnormalises) — it computes the
    paper's controller from the observation alone and returns normalised
    actions like the env's (``u / (v_max, omega_max)``, clipped to [-1, 1]; zeros in
    the residual action mode, where ``a = 0`` is this controller; float32, or float64
    for float64 observations):

    * one robot's observation ``(D,)`` -> ``(2,)``; a batch ``(N, D)`` -> ``(N, 2)``;
    * the ParallelEnv's observation dict ``{agent: (D,)}`` -> ``{agent: (2,)}``
      (the same agents, in the same order; ready for ``env.step``);
    * for the centralised Gymnasium views a joint observation ``(m D,)`` ->
      ``(2 m,)`` and a batch ``(B, m D)`` -> ``(B, 2 m)``.

    Args:
        env: The environment (or a :class:`~formation_envs.config.ScenarioConfig`).
    """

    def __init__(self, env: Any) -> None:
        config, self.joint, self._normalizer = _describe_view(env)
        self.config = config
        self.layout = ObservationLayout.from_config(config)
        self.params = ExpertParams.from_config(config)
        self.m = config.m

    def controls(self, observation: np.ndarray) -> np.ndarray:
        """Physical controls (v [m/s], omega [rad/s]) ``(..., 2)`` for per-robot observations
        (float64; exact, also with unlimited control limits)."""
        obs = np.asarray(observation, dtype=np.float64)
        return expert_controls(self.layout.unpack(obs), self.params)

    def predict(
        self,
        observation: np.ndarray | Mapping[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray | dict[str, np.ndarray], Any]:
        """SB3-style ``predict``: ``(actions, state)``; the expert is deterministic and stateless.

        ``observation`` may be the ParallelEnv's dict ``{agent: obs}``; the actions are then
        a dict ``{agent: action}``.
        """
        if isinstance(observation, Mapping):
            if self.joint:
                raise ValueError("observation: a dict of per-agent observations, but this "
                                 "policy was built for a centralised (joint) view")
            agents = list(observation)
            if not agents:
                return {}, state
            try:
                batch = np.stack([np.asarray(observation[a]) for a in agents])
            except ValueError as exc:
                raise ValueError(f"observation: the agents' observations differ in shape "
                                 f"({exc})") from exc
            actions = self.predict(batch, state, episode_start, deterministic)[0]
            return dict(zip(agents, actions, strict=True)), state
        observation = np.asarray(observation)
        out_dtype = np.float64 if observation.dtype == np.float64 else np.float32
        obs = observation.astype(np.float64)
        if self._normalizer is not None:
            obs = np.asarray(self._normalizer.unnormalize_obs(obs), dtype=np.float64)
        lead = obs.shape[:-1]
        if self.joint:
            if obs.shape[-1] != self.m * self.layout.size:
                raise ValueError(f"observation: expected a last axis of {self.m * self.layout.size} "
                                 f"(joint view), got shape {obs.shape}")
            obs = obs.reshape(*lead, self.m, self.layout.size)
        if self.config.action_mode == "residual":  # the paper's controller is a = 0
            action = np.zeros((*obs.shape[:-1], 2))
        else:
            action = to_actions(self.controls(obs), self.config)
        if self.joint:
            action = action.reshape(*lead, 2 * self.m)
        return action.astype(out_dtype), state

    def __call__(self, observation: np.ndarray | Mapping[str, np.ndarray]):
        return self.predict(observation)[0]


class RandomPolicy:
    """Uniform random normalised actions in ``[-1, 1]``, with SB3's ``predict``.

    By default one generator (``seed``) draws every batch. After :meth:`reset` with
    episode seeds, row ``i`` of a batch ``(N, ..., D)`` draws from its own generator
    ``default_rng(seeds[i] + RANDOM_SEED_OFFSET)``, so an episode's actions do not
    depend on which other episodes run beside it (what the rollout loop uses).

    Args:
        action_dim: Action entries per observation row (2, or ``2 m`` for joint views).
        seed: Seed of the shared generator.
    """

    def __init__(self, action_dim: int = 2, seed: int | None = None) -> None:
        self.action_dim = action_dim
        self.rng = np.random.default_rng(seed)
        self._episode_rngs: list[np.random.Generator] | None = None

    def reset(self, seeds: Sequence[int | None]) -> None:
        """One generator per episode (batch row) from its seed."""
        self._episode_rngs = [np.random.default_rng(None if s is None else int(s)
                                                    + RANDOM_SEED_OFFSET) for s in seeds]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        shape = np.asarray(observation).shape[:-1]
        rngs = self._episode_rngs
        if rngs is not None and len(shape) >= 1 and shape[0] == len(rngs):
            out = np.stack([g.uniform(-1, 1, size=(*shape[1:], self.action_dim)) for g in rngs])
        else:
            out = self.rng.uniform(-1, 1, size=(*shape, self.action_dim))
        return out.astype(np.float32), state


class ZeroPolicy:
    """Robots that stand still: action 0 (v = omega = 0)."""

    def __init__(self, action_dim: int = 2) -> None:
        self.action_dim = action_dim

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        shape = np.asarray(observation).shape[:-1]
        return np.zeros((*shape, self.action_dim), dtype=np.float32), state


class ModelPolicy:
    """A model with SB3's ``predict`` over per-robot rows ``(R, D)``, lifted to any batch
    shape ``(..., D)`` and fed the observations normalised with saved ``VecNormalize``
    statistics (anything with ``normalize_obs``) when given.

    Args:
        model: An SB3 model or policy (or any object with ``predict``).
        vecnormalize: Observation statistics, or ``None`` for raw observations.
        deterministic: Use the mean action (overrides ``predict``'s argument).
        obs_dtype: dtype the model sees (float32 for SB3 models).
    """

    def __init__(self, model: Any, vecnormalize: Any = None, deterministic: bool = True,
                 obs_dtype: Any = np.float32) -> None:
        self.model = model
        self.vecnormalize = vecnormalize
        self.deterministic = deterministic
        self.obs_dtype = np.dtype(obs_dtype)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        lead, d = obs.shape[:-1], obs.shape[-1]
        rows = obs.reshape(-1, d).astype(self.obs_dtype)
        if self.vecnormalize is not None:
            rows = np.asarray(self.vecnormalize.normalize_obs(rows), dtype=self.obs_dtype)
        action, state = self.model.predict(rows, state=state, episode_start=episode_start,
                                           deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float64).reshape(*lead, 2), state


class FunctionPolicy:
    """A plain function ``observations (R, D) -> normalised actions (R, 2)`` as an actor."""

    def __init__(self, fn: Any) -> None:
        self.fn = fn

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float64)
        rows = obs.reshape(-1, obs.shape[-1])
        action = np.asarray(self.fn(rows), dtype=np.float64)
        return action.reshape(*obs.shape[:-1], 2), state


#: The actors of this module, which take any batch shape ``(..., D)`` as they are.
_NATIVE = (ExpertPolicy, RandomPolicy, ZeroPolicy, ModelPolicy, FunctionPolicy)


def as_actor(policy: Any, config: ScenarioConfig) -> Any:
    """The actor for a policy given by name or object.

    Args:
        policy: ``"expert"`` (Algorithm III.1), ``"random"``, ``"zero"``, an actor of
            this module, any other object with SB3's ``predict`` over per-robot rows
            ``(R, D)`` (wrapped in :class:`ModelPolicy`, observations in the config's
            observation dtype), or a callable ``(R, D) -> (R, 2)`` normalised actions.
        config: The scenario the actor will run in.

    Raises:
        ValueError: an unknown name or an object that is neither.
    """
    if isinstance(policy, str):
        named = {"expert": lambda: ExpertPolicy(config), "random": RandomPolicy,
                 "zero": ZeroPolicy}
        if policy not in named:
            raise ValueError(f"policy: expected 'expert', 'random', 'zero', an object with "
                             f"predict() or a callable, got {policy!r}")
        return named[policy]()
    if isinstance(policy, _NATIVE):
        return policy
    if hasattr(policy, "predict"):
        return ModelPolicy(policy, obs_dtype=config.observation.dtype)
    if callable(policy):
        return FunctionPolicy(policy)
    raise ValueError(f"policy: unsupported policy {policy!r}")
