r"""Actors: everything that picks the robots' controls, behind one protocol.

Every actor here — the paper's expert, a random or a zero policy, a loaded model —
has SB3's ``predict(observation, state=None, episode_start=None, deterministic=True)
-> (action, state)`` (:class:`Actor`, as SB3's ``PolicyPredictor``), over per-robot
observations with any leading batch shape ``(..., D)`` and normalised actions
``(..., 2)`` in :math:`[-1, 1]`. The map between normalised actions and physical
controls is written once, in :mod:`~formation_envs.actions` (below the views, which
decode actions with it). An actor that
computes physical controls itself (the expert, which stays exact with unlimited
limits) also has ``controls(observation)``; :func:`actor_controls` is the one
adapter from any actor to the simulator's physical controls, used by the rollout
loop and the environment views. The simulator knows nothing of controllers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .actions import actions_towards, to_controls
from .config import ScenarioConfig
from .expert import ExpertParams, expert_controls
from .observations import ObservationLayout
from .sim import FormationSim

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
    """``(config, joint, normalizer)`` of any environment view (wrapped or not).

    Views are recognised by what they declare, not by their classes (which sit above this
    module): every view of :mod:`formation_envs.envs` has a ``config`` and a class attribute
    ``joint_observations`` (True where one observation holds every robot's, as in the
    centralised Gymnasium views; False for per-robot rows).
    """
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
    base = env
    while base is not None and not hasattr(base, "joint_observations"):
        # Gymnasium wrappers (.unwrapped) and SB3 VecEnv wrappers (.venv)
        inner = getattr(base, "unwrapped", None)
        base = getattr(base, "venv", None) if inner is None or inner is base else inner
    config = getattr(base, "config", None)
    if base is not None and isinstance(config, ScenarioConfig):
        return config, bool(base.joint_observations), normalizer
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
    the residual action mode, where ``a = 0`` is this controller; in the increment and
    lowpass modes the action that steers the last command towards it, as far as one step
    allows; float32, or float64 for float64 observations):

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
        action = actions_towards(self.controls(obs), self.config, obs)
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
