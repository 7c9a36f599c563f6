"""Policies that share SB3's ``predict`` signature: the paper's expert and a random baseline."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .config import ScenarioConfig
from .expert import ExpertParams, expert_controls
from .observations import ObservationLayout


def _describe_view(env: Any) -> tuple[ScenarioConfig, bool, Any]:
    """``(config, joint, normalizer)`` of any environment view (wrapped or not)."""
    from .envs.gym_env import FormationGymEnv
    from .envs.parallel import FormationParallelEnv
    from .envs.vector import FormationVectorEnv
    from .sim import FormationSim

    if isinstance(env, ScenarioConfig):
        return env, False, None
    if isinstance(env, FormationSim):
        return env.config, False, None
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
    actions like the env's (``u / (v_max, omega_max)``, clipped to [-1, 1];
    float32, or float64 for float64 observations):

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
        self._scale = config.action_scale

    def controls(self, observation: np.ndarray) -> np.ndarray:
        """Physical controls (v [m/s], omega [rad/s]) ``(..., 2)`` for per-robot observations."""
        return expert_controls(self.layout.unpack(observation), self.params)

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
        action = np.clip(self.controls(obs) / self._scale, -1.0, 1.0)
        if self.joint:
            action = action.reshape(*lead, 2 * self.m)
        return action.astype(out_dtype), state

    def __call__(self, observation: np.ndarray | Mapping[str, np.ndarray]):
        return self.predict(observation)[0]


class RandomPolicy:
    """Uniform random normalised actions, with the same ``predict`` signature.

    Args:
        action_dim: Action entries per observation row (2, or ``2 m`` for joint views).
        seed: Seed of the policy's own generator.
    """

    def __init__(self, action_dim: int = 2, seed: int | None = None) -> None:
        self.action_dim = action_dim
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        lead = np.asarray(observation).shape[:-1]
        return self.rng.uniform(-1, 1, size=(*lead, self.action_dim)).astype(np.float32), state
