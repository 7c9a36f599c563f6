"""The RL algorithms ``train`` knows, and turning YAML hyperparameters into SB3 arguments.

Names are lower case: ``ppo``, ``a2c``, ``sac``, ``td3`` (stable-baselines3),
``tqc``, ``trpo``, ``crossq`` (sb3-contrib) and ``ppo_caps`` (PPO with a smoothness
penalty on its action map, :mod:`baselines.caps_ppo`). ``bc`` (behaviour cloning, see
:mod:`baselines.bc`) produces a PPO model. Libraries are imported only when an
algorithm is used.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

#: ``name -> (module, class)`` of every algorithm.
ALGOS: dict[str, tuple[str, str]] = {
    "ppo": ("stable_baselines3", "PPO"),
    "a2c": ("stable_baselines3", "A2C"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "tqc": ("sb3_contrib", "TQC"),
    "trpo": ("sb3_contrib", "TRPO"),
    "crossq": ("sb3_contrib", "CrossQ"),
    "ppo_caps": ("baselines.caps_ppo", "CAPSPPO"),
}
#: Algorithms whose policy is an ``ActorCriticPolicy`` (Gaussian head, value function).
ON_POLICY = frozenset({"ppo", "a2c", "trpo", "ppo_caps"})
#: The algorithm a behaviour-cloned (``bc``) model is saved as.
BC_MODEL_ALGO = "ppo"

_ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU",
                "gelu": "GELU", "silu": "SiLU"}


def algo_names() -> list[str]:
    """Every trainable algorithm (``bc`` included)."""
    return [*ALGOS, "bc"]


def check_algo(name: str) -> str:
    """The lower-case algorithm name.

    Raises:
        ValueError: unknown algorithm.
    """
    key = str(name).lower()
    if key not in ALGOS and key != "bc":
        raise ValueError(f"algo: unknown algorithm {name!r}; available: {', '.join(algo_names())}")
    return key


def algo_class(name: str) -> type:
    """The SB3 class of algorithm ``name`` (``bc`` -> PPO)."""
    key = check_algo(name)
    module, cls = ALGOS[BC_MODEL_ALGO if key == "bc" else key]
    try:
        return getattr(importlib.import_module(module), cls)
    except ImportError as exc:
        raise ImportError(
            f"algo {key}: needs {exc.name or module}: pip install 'formation-envs[train]'"
        ) from exc


_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def yaml_number(value: Any) -> Any:
    """YAML 1.1 reads ``3e-4`` (no dot) as a string: such strings become numbers."""
    if isinstance(value, str) and _NUMBER.match(value.strip()):
        x = float(value)
        return int(x) if x.is_integer() and "." not in value else x
    return value


#: Prefix of a hyperparameter that decays linearly to 0 over the run: ``"linear:3.0e-4"``.
LINEAR_SCHEDULE = "linear:"


def is_schedule(value: Any) -> bool:
    """Whether a hyperparameter value is a schedule over the run's ``timesteps``."""
    return isinstance(value, str) and value.startswith(LINEAR_SCHEDULE)


def _schedule(key: str, value: Any) -> Any:
    """``"linear:3e-4"`` -> a linear decay from 3e-4 to 0 over training; numbers unchanged."""
    if is_schedule(value):
        try:
            start = float(value.split(":", 1)[1])
        except ValueError:
            raise ValueError(
                f"hyperparams.{key}: expected 'linear:<number>', got {value!r}"
            ) from None

        def linear(progress_remaining: float) -> float:
            return progress_remaining * start

        return linear
    return value


def _policy_kwargs(raw: Mapping[str, Any]) -> dict[str, Any]:
    import torch

    out = dict(raw)
    act = out.get("activation_fn")
    if isinstance(act, str):
        if act.lower() not in _ACTIVATIONS:
            raise ValueError(f"hyperparams.policy_kwargs.activation_fn: unknown {act!r}; "
                             f"available: {', '.join(_ACTIVATIONS)}")
        out["activation_fn"] = getattr(torch.nn, _ACTIVATIONS[act.lower()])
    return out


def _action_noise(raw: Mapping[str, Any], n_envs: int) -> Any:
    from stable_baselines3.common.noise import (
        NormalActionNoise,
        OrnsteinUhlenbeckActionNoise,
        VectorizedActionNoise,
    )

    kind = str(raw.get("type", "normal")).lower()
    sigma = raw.get("sigma", 0.1)
    if not isinstance(sigma, (int, float)) or sigma < 0:
        raise ValueError(f"hyperparams.action_noise.sigma: expected a number >= 0, got {sigma!r}")
    classes = {"normal": NormalActionNoise, "ornstein_uhlenbeck": OrnsteinUhlenbeckActionNoise}
    if kind not in classes:
        raise ValueError(f"hyperparams.action_noise.type: expected one of {sorted(classes)}, "
                         f"got {kind!r}")
    base = classes[kind](mean=np.zeros(2), sigma=float(sigma) * np.ones(2))
    # one independent noise process per VecEnv row (every robot explores on its own)
    return VectorizedActionNoise(base, n_envs) if n_envs > 1 else base


def _init_parameters(cls: type) -> set[str]:
    """The keyword names ``cls(...)`` takes: its own, and its bases' while each passes
    ``**kwargs`` on (``CAPSPPO`` adds three to PPO's)."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(klass.__init__).parameters
        names |= set(params)
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
            break
    return names


def sb3_kwargs(algo: str, hyperparams: Mapping[str, Any], n_envs: int) -> dict[str, Any]:
    """Constructor keyword arguments of algorithm ``algo`` from YAML hyperparameters.

    Handles ``policy_kwargs.activation_fn`` given by name, ``action_noise``
    given as ``{type, sigma}``, and ``"linear:<x>"`` schedules for the learning
    rate and PPO's clip range.

    Args:
        algo: Algorithm name.
        hyperparams: The config file's ``hyperparams`` mapping.
        n_envs: Rows of the VecEnv (scenario copies times robots).

    Raises:
        ValueError: a key the algorithm's constructor does not take.
    """
    cls = algo_class(algo)
    allowed = _init_parameters(cls) - {"self", "env", "policy", "args", "kwargs"}
    out: dict[str, Any] = {}
    for key, value in hyperparams.items():
        if key not in allowed:
            raise ValueError(f"hyperparams.{key}: unknown for {cls.__name__} "
                             f"(allowed: {', '.join(sorted(allowed))})")
        value = yaml_number(value)
        if key == "policy_kwargs":
            if not isinstance(value, Mapping):
                raise ValueError("hyperparams.policy_kwargs: expected a mapping")
            value = _policy_kwargs(value)
        elif key == "action_noise" and value is not None:
            if not isinstance(value, Mapping):
                raise ValueError("hyperparams.action_noise: expected {type, sigma}")
            value = _action_noise(value, n_envs)
        elif key in ("learning_rate", "clip_range", "clip_range_vf"):
            value = _schedule(key, value)
        out[key] = value
    return out
