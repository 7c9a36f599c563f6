"""Versioned training configs: ``baselines/configs/<algo>.yaml``, loaded with ``yaml.safe_load``.

A config file (``version: 1``) has these top-level keys::

    version: 1                # format version of this file (required)
    algo: ppo                 # ppo | a2c | sac | td3 | tqc | trpo | crossq | bc
    scenario: triangle        # scenario name or Gymnasium ID
    env: {}                   # config overrides of the scenario (as --set)
    n_envs: 16                # scenario copies B; the VecEnv has B * m robot rows
    timesteps: 2000000        # SB3 timesteps = robot-steps (B * m per env step)
    seed: 0
    torch_threads: 1
    vecnormalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
    hyperparams: {...}        # keyword arguments of the SB3 algorithm
    checkpoint: {every: 200000, keep: 3, replay_buffer: false}
    log: {every: 10000}       # learning-curve rows every this many timesteps
    eval: {episodes: 20, seed: 1000}   # the final comparison with the expert
    bc: {...}                 # behaviour cloning (bc.yaml; used by --init-from-expert)

Unknown keys are refused, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from formation_envs.validation import integer

from .algos import check_algo
from .overrides import merge_dotted, merge_overrides, parse_overrides, parse_value

#: Format version this code reads.
CONFIG_VERSION = 1
#: Folder of the shipped configs.
CONFIG_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")

#: Allowed top-level keys with their defaults (``None``: required or free-form).
DEFAULTS: dict[str, Any] = {
    "version": None,
    "algo": None,
    "scenario": "triangle",
    "env": {},
    "n_envs": 8,
    "timesteps": 100_000,
    "seed": 0,
    "torch_threads": 1,
    "vecnormalize": {"norm_obs": True, "norm_reward": True, "clip_obs": 10.0,
                     "clip_reward": 10.0},
    "hyperparams": {},
    "checkpoint": {"every": 100_000, "keep": 3, "replay_buffer": False},
    "log": {"every": 10_000},
    "eval": {"episodes": 20, "seed": 1000},
    "bc": {},
}
#: Allowed keys of the nested sections that have fixed keys.
SECTION_KEYS: dict[str, tuple[str, ...]] = {
    "vecnormalize": ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon"),
    "checkpoint": ("every", "keep", "replay_buffer"),
    "log": ("every",),
    "eval": ("episodes", "seed"),
    "bc": ("dataset", "training", "dagger", "finetune"),
}
_INT_KEYS = ("n_envs", "timesteps", "seed", "torch_threads")


def config_path(algo: str) -> str:
    """The shipped config of ``algo``."""
    return os.path.join(CONFIG_DIR, f"{check_algo(algo)}.yaml")


def read_yaml(path: str) -> dict[str, Any]:
    """A YAML mapping from ``path`` (``yaml.safe_load``).

    Raises:
        ValueError: missing, unreadable, not YAML or not a mapping.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except FileNotFoundError:
        raise ValueError(f"config: no such file {path!r}") from None
    except (OSError, yaml.YAMLError) as exc:
        reason = " ".join(str(exc).split())
        raise ValueError(f"config: cannot read {path!r} ({reason})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"config: {path!r} must hold a mapping of keys")
    return data


def check_run_sections(cfg: Mapping[str, Any]) -> None:
    """Check the ``checkpoint``, ``log`` and ``eval`` sections every framework's config
    shares (SB3 here, RLlib in :mod:`baselines.rllib_train`).

    Raises:
        ValueError: a count out of range (the message names the dotted field).
    """
    for name, low in (("checkpoint.every", 1), ("checkpoint.keep", 1), ("log.every", 1),
                      ("eval.episodes", 0), ("eval.seed", 0)):
        section, key = name.split(".")
        integer(name, cfg[section][key], low=low)


#: ``timesteps`` of a run bounded by ``--max-minutes`` alone (more than any run reaches).
WALL_TIME_ONLY = 10**12


def apply_arguments(raw: dict[str, Any], args: Any, counts: Mapping[str, Any]) -> None:
    """Apply the command-line settings every framework shares to a raw config, in place:
    ``-o`` and ``--hp`` overrides, ``--set`` env overrides, ``--scenario``,
    ``--timesteps``, ``--seed``, ``--eval-episodes`` and the framework's own ``counts``
    (``{config key: value or None}``). ``--max-minutes`` without ``--timesteps`` lifts
    the config's ``timesteps`` (:data:`WALL_TIME_ONLY`): a wall-time budget is not
    silently capped by a default step count."""
    apply_dotted(raw, args.override, "", "-o")
    apply_dotted(raw, args.hp, "hyperparams", "--hp")
    raw["env"] = merge_overrides(raw.get("env") or {}, parse_overrides(args.env))
    for key, value in (("scenario", args.scenario), ("timesteps", args.timesteps),
                       ("seed", args.seed), *counts.items()):
        if value is not None:
            raw[key] = value
    if args.timesteps is None and getattr(args, "max_minutes", None) is not None:
        raw["timesteps"] = WALL_TIME_ONLY
    if args.eval_episodes is not None:
        raw.setdefault("eval", {})["episodes"] = args.eval_episodes


def validate(raw: Mapping[str, Any], source: str = "config") -> dict[str, Any]:
    """Fill defaults and check a config mapping.

    Raises:
        ValueError: wrong version, unknown keys or values of the wrong type
            (message starts with the dotted key).
    """
    if raw.get("version") != CONFIG_VERSION:
        raise ValueError(f"version: {source} has version {raw.get('version')!r}; this code "
                         f"reads version {CONFIG_VERSION}")
    unknown = sorted(set(raw) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown config key in {source} "
                         f"(allowed: {', '.join(DEFAULTS)})")
    cfg: dict[str, Any] = copy.deepcopy(DEFAULTS)
    for key, value in raw.items():
        if isinstance(DEFAULTS[key], dict):
            if value is None:
                value = {}
            if not isinstance(value, Mapping):
                raise ValueError(f"{key}: expected a mapping, got {value!r}")
            allowed = SECTION_KEYS.get(key)
            if allowed is not None:
                bad = sorted(set(value) - set(allowed))
                if bad:
                    raise ValueError(f"{key}.{bad[0]}: unknown key (allowed: {', '.join(allowed)})")
            cfg[key] = {**cfg[key], **copy.deepcopy(dict(value))}
        else:
            cfg[key] = value
    if cfg["algo"] is None:
        raise ValueError(f"algo: missing in {source}")
    cfg["algo"] = check_algo(cfg["algo"])
    if not isinstance(cfg["scenario"], str):
        raise ValueError(f"scenario: expected a name, got {cfg['scenario']!r}")
    for key in _INT_KEYS:
        integer(key, cfg[key], low=0 if key in ("seed", "timesteps") else 1)
    check_run_sections(cfg)
    return cfg


def load_config(path: str) -> dict[str, Any]:
    """Read and validate a config file."""
    return validate(read_yaml(path), path)


def apply_dotted(cfg: dict[str, Any], items: Sequence[str], prefix: str, flag: str) -> None:
    """Apply ``key=value`` items to ``cfg``, below ``cfg[prefix]`` when ``prefix`` is given
    (``--hp n_steps=32`` is ``hyperparams.n_steps``; ``-o eval.episodes=2`` has no prefix).

    Raises:
        ValueError: an item without ``=`` or unparseable YAML.
    """
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"{flag}: expected key=value, got {item!r}")
        dotted = f"{prefix}.{key}" if prefix else key
        if prefix and not isinstance(cfg.get(prefix), dict):
            cfg[prefix] = {}
        merge_dotted(cfg, dotted, parse_value(text, dotted))


def dump(cfg: Mapping[str, Any]) -> str:
    """YAML text of a config (for the copy in the run directory)."""
    return yaml.safe_dump(dict(cfg), sort_keys=False, default_flow_style=None)
