"""The one training config of ``python -m baselines.train``, for SB3 and RLlib alike: its
schema, validation, the shipped files, the command-line settings, fresh and resumed runs.

A config file (``version: 1``, read with ``yaml.safe_load``) has the keys every framework
shares::

    version: 1                # format version of this file (required)
    framework: sb3            # sb3 (the default when absent) | rllib
    algo: ppo                 # sb3: ppo | a2c | sac | td3 | tqc | trpo | crossq | bc; rllib: ppo
    scenario: triangle        # scenario name or Gymnasium ID
    env: {}                   # config overrides of the scenario (as --set)
    timesteps: 2000000        # robot-steps (one env step of an m-robot scenario is m)
    seed: 0
    torch_threads: 1
    hyperparams: {...}        # sb3: the algorithm's keyword arguments; rllib: PPOConfig.training
    checkpoint: {every: 200000, keep: 3}
    log: {every: 10000}       # learning-curve rows every this many timesteps
    eval: {episodes: 20, seed: 1000}   # the final comparison with the expert

and the framework's own (:data:`SCHEMAS`): SB3 ``n_envs``, ``vecnormalize``,
``checkpoint.replay_buffer`` and ``bc`` (behaviour cloning, ``bc.yaml``); RLlib
``num_env_runners``, ``num_envs_per_env_runner``, ``policies``, ``reward_scale`` and
``model``. Unknown keys are refused, so a typo never silently falls back to a default;
every error names the dotted field and what it accepts.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml

from formation_envs.config import ScenarioConfig
from formation_envs.sim import make_sim
from formation_envs.validation import boolean, integer

from .algos import check_algo, is_schedule
from .overrides import (
    make_config,
    merge_dotted,
    merge_overrides,
    parse_overrides,
    parse_value,
    resolve_scenario,
)
from .runs import CONFIG_COPY, FRAMEWORKS, Run, framework_of_run

#: Format version this code reads.
CONFIG_VERSION = 1
#: Folder of the shipped configs (SB3: ``<algo>.yaml``; RLlib: ``rllib/<algo>.yaml``).
CONFIG_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")
#: ``timesteps`` of a run bounded by ``--max-minutes`` alone (more than any run reaches).
WALL_TIME_ONLY = 10**12
#: Algorithms the RLlib path trains.
RLLIB_ALGOS = ("ppo",)
#: RLlib ``policies``: one module every robot uses, or one per robot.
POLICY_MODES = ("shared", "per_robot")


@dataclass(frozen=True)
class Schema:
    """The keys of one framework's config.

    Attributes:
        defaults: Allowed top-level keys with their defaults (a dict: a section).
        sections: Allowed keys of the sections that have fixed keys.
        integers: ``dotted key -> lowest allowed value``.
        positives: Dotted keys of finite numbers > 0.
        booleans: Dotted keys of ``true`` / ``false``.
        choices: ``dotted key -> allowed values``.
    """

    defaults: dict[str, Any]
    sections: dict[str, tuple[str, ...]]
    integers: dict[str, int]
    positives: tuple[str, ...] = ()
    booleans: tuple[str, ...] = ()
    choices: dict[str, tuple[str, ...]] = field(default_factory=dict)


def _common(**defaults: Any) -> dict[str, Any]:
    out: dict[str, Any] = {
        "version": None, "framework": None, "algo": None, "scenario": "triangle", "env": {},
        "timesteps": 100_000, "seed": 0, "torch_threads": 1, "hyperparams": {},
        "checkpoint": {"every": 100_000, "keep": 3}, "log": {"every": 10_000},
        "eval": {"episodes": 20, "seed": 1000},
    }
    out.update(defaults)
    return out


_COMMON_INTEGERS = {"timesteps": 0, "seed": 0, "torch_threads": 1, "checkpoint.every": 1,
                    "checkpoint.keep": 1, "log.every": 1, "eval.episodes": 0, "eval.seed": 0}

#: The config schema of each framework.
SCHEMAS: dict[str, Schema] = {
    "sb3": Schema(
        defaults=_common(
            n_envs=8,
            vecnormalize={"norm_obs": True, "norm_reward": True, "clip_obs": 10.0,
                          "clip_reward": 10.0},
            checkpoint={"every": 100_000, "keep": 3, "replay_buffer": False},
            bc={},
            team_sizes=[],
            env_variants=[],
        ),
        sections={
            "vecnormalize": ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon"),
            "checkpoint": ("every", "keep", "replay_buffer"),
            "log": ("every",),
            "eval": ("episodes", "seed"),
            "bc": ("dataset", "training", "dagger", "finetune"),
        },
        integers={**_COMMON_INTEGERS, "n_envs": 1},
        positives=("vecnormalize.clip_obs", "vecnormalize.clip_reward", "vecnormalize.epsilon"),
        booleans=("vecnormalize.norm_obs", "vecnormalize.norm_reward",
                  "checkpoint.replay_buffer"),
    ),
    "rllib": Schema(
        defaults=_common(
            algo="ppo", timesteps=100_000, num_env_runners=2, num_envs_per_env_runner=1,
            policies="shared", reward_scale=1.0, model={}, obs_filter=False,
        ),
        sections={"checkpoint": ("every", "keep"), "log": ("every",),
                  "eval": ("episodes", "seed")},
        integers={**_COMMON_INTEGERS, "num_env_runners": 0, "num_envs_per_env_runner": 1},
        positives=("reward_scale",),
        booleans=("obs_filter",),
        choices={"policies": POLICY_MODES},
    ),
}


def check_rllib_algo(name: Any) -> str:
    """The lower-case algorithm name of an RLlib run.

    Raises:
        ValueError: an algorithm the RLlib path does not train.
    """
    key = str(name).lower()
    if key not in RLLIB_ALGOS:
        raise ValueError(f"algo: framework rllib trains {', '.join(RLLIB_ALGOS)}; got {name!r}")
    return key


def check_framework(name: Any) -> str:
    """``sb3`` or ``rllib``.

    Raises:
        ValueError: anything else.
    """
    if name not in FRAMEWORKS:
        raise ValueError(f"framework: expected one of {', '.join(FRAMEWORKS)}, got {name!r}")
    return str(name)


def config_path(algo: str, framework: str = "sb3") -> str:
    """The shipped config of ``algo`` (``configs/<algo>.yaml``, RLlib ``configs/rllib/``)."""
    if check_framework(framework) == "rllib":
        return os.path.join(CONFIG_DIR, "rllib", f"{check_rllib_algo(algo)}.yaml")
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


_ABSENT = object()


def _get(cfg: Mapping[str, Any], dotted: str) -> Any:
    """``cfg[a][b]`` for ``"a.b"``; :data:`_ABSENT` for an optional key not given."""
    node: Any = cfg
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _ABSENT
        node = node[part]
    return node


def _set(cfg: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    node = cfg
    for part in parents:
        node = node[part]
    node[last] = value


def validate(raw: Mapping[str, Any], source: str = "config",
             framework: str | None = None) -> dict[str, Any]:
    """Fill defaults and check a config mapping of either framework.

    Args:
        raw: The mapping (a config file's content, after command-line settings).
        source: Where it came from (for the messages).
        framework: The framework it must be for (a mapping without ``framework`` is
            taken to be for it; ``None``: whichever it says, SB3 when it says none).

    Returns:
        The config with every key of its framework's schema, ``framework`` included.

    Raises:
        ValueError: wrong version or framework, unknown keys, values of the wrong type
            or out of range (the message starts with the dotted key and says what is
            allowed).
    """
    if raw.get("version") != CONFIG_VERSION:
        raise ValueError(f"version: {source} has version {raw.get('version')!r}; this code "
                         f"reads version {CONFIG_VERSION}")
    fw = check_framework(raw.get("framework") or framework or "sb3")
    if framework is not None and fw != framework:
        raise ValueError(f"framework: {source} is for {fw!r}, expected {framework!r}")
    schema = SCHEMAS[fw]
    unknown = sorted(set(raw) - set(schema.defaults))
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown config key in {source} (framework {fw}; "
                         f"allowed: {', '.join(schema.defaults)})")
    cfg: dict[str, Any] = copy.deepcopy(schema.defaults)
    for key, value in raw.items():
        if isinstance(schema.defaults[key], dict):
            value = {} if value is None else value
            if not isinstance(value, Mapping):
                raise ValueError(f"{key}: expected a mapping, got {value!r}")
            allowed = schema.sections.get(key)
            bad = sorted(set(value) - set(allowed)) if allowed is not None else []
            if bad:
                raise ValueError(f"{key}.{bad[0]}: unknown key (allowed: {', '.join(allowed)})")
            cfg[key] = {**cfg[key], **copy.deepcopy(dict(value))}
        else:
            cfg[key] = value
    cfg["framework"] = fw
    if cfg["algo"] is None:
        raise ValueError(f"algo: missing in {source}")
    cfg["algo"] = check_rllib_algo(cfg["algo"]) if fw == "rllib" else check_algo(cfg["algo"])
    if not isinstance(cfg["scenario"], str):
        raise ValueError(f"scenario: expected a name, got {cfg['scenario']!r}")
    for key, low in schema.integers.items():
        integer(key, _get(cfg, key), low=low)
    for key in schema.positives:
        value = _get(cfg, key)
        if value is _ABSENT:  # optional (vecnormalize.epsilon): SB3's default
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 < value < math.inf:
            raise ValueError(f"{key}: expected a finite number > 0, got {value!r}")
        _set(cfg, key, float(value))
    for key in schema.booleans:
        boolean(key, _get(cfg, key))
    for key, options in schema.choices.items():
        if _get(cfg, key) not in options:
            raise ValueError(f"{key}: expected one of {', '.join(options)}, "
                             f"got {_get(cfg, key)!r}")
    if "team_sizes" in cfg:
        cfg["team_sizes"] = check_team_sizes(cfg["team_sizes"])
    if "env_variants" in cfg:
        cfg["env_variants"] = check_env_variants(cfg["env_variants"])
        if cfg["env_variants"] and cfg.get("team_sizes"):
            raise ValueError("env_variants: give either team_sizes or env_variants, not both "
                             f"(team_sizes = {cfg['team_sizes']!r})")
    return cfg


def check_team_sizes(value: Any) -> list[int]:
    """``team_sizes``: a list of distinct robot counts >= 2 (empty: the scenario's own team).

    Raises:
        ValueError: not a list, or an entry that is not an integer >= 2 or repeats.
    """
    if value is None:
        return []
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"team_sizes: expected a list of robot counts (e.g. [3, 4, 5, 8, 9]), "
                         f"got {value!r}")
    sizes = [integer("team_sizes[]", m, low=2, high=64) for m in value]
    if len(set(sizes)) != len(sizes):
        raise ValueError(f"team_sizes: each size once, got {list(value)!r}")
    return sizes


def check_env_variants(value: Any) -> list[dict[str, Any]]:
    """``env_variants``: a list of non-empty override mappings (empty list: no variants).

    Raises:
        ValueError: not a list, or an entry that is not a non-empty mapping.
    """
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"env_variants: expected a list of override mappings (e.g. "
                         f"[{{obstacles: [[1.0, 0.1, 0.2]]}}, ...]), got {value!r}")
    for i, variant in enumerate(value):
        if not isinstance(variant, Mapping) or not variant:
            raise ValueError(f"env_variants[{i}]: expected a non-empty mapping of scenario "
                             f"overrides, got {variant!r}")
    return [copy.deepcopy(dict(v)) for v in value]


def team_configs(cfg: Mapping[str, Any]) -> list[ScenarioConfig]:
    """The scenario configs a run trains on: the scenario with its ``env`` overrides; with
    ``team_sizes`` one per size (``procedural.m`` set to it); with ``env_variants`` one per
    variant (its overrides merged over ``env``), e.g. obstacles moved about so that a
    policy has to react to where the obstacle is rather than learn one place by heart.

    Raises:
        ValueError: a bad override (a variant's names its index), or ``team_sizes`` for a
            scenario with a fixed team.
    """
    base = make_config(cfg["scenario"], cfg["env"])
    variants = cfg.get("env_variants") or []
    if variants:
        configs = []
        for i, variant in enumerate(variants):
            try:
                configs.append(make_config(cfg["scenario"], merge_overrides(cfg["env"], variant)))
            except ValueError as e:
                raise ValueError(f"env_variants[{i}]: {e}") from e
        return configs
    sizes = cfg.get("team_sizes") or []
    if not sizes:
        return [base]
    if base.procedural is None:
        raise ValueError(f"team_sizes: only a generated scenario (procedural) can change its "
                         f"team size; {cfg['scenario']!r} has one team of {base.m} robots")
    return [make_config(cfg["scenario"], merge_overrides(cfg["env"], {"procedural": {"m": m}}))
            for m in sizes]


def load_config(path: str, framework: str | None = None) -> dict[str, Any]:
    """Read and validate a config file (of ``framework``, if given)."""
    return validate(read_yaml(path), path, framework)


def framework_of_file(path: str) -> str:
    """The framework a config file is for (``sb3`` when it says none)."""
    return str(read_yaml(path).get("framework") or "sb3")


def dump(cfg: Mapping[str, Any]) -> str:
    """YAML text of a config (for the copy in the run directory)."""
    return yaml.safe_dump(dict(cfg), sort_keys=False, default_flow_style=None)


# -- the command line ----------------------------------------------------------------------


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


def apply_arguments(raw: dict[str, Any], args: Any, counts: Mapping[str, Any]) -> None:
    """Apply the command-line settings every framework shares to a raw config, in place:
    ``-o`` and ``--hp`` overrides, ``--set`` env overrides, ``--scenario``,
    ``--timesteps``, ``--seed``, ``--eval-episodes`` and the framework's own ``counts``
    (``{config key: value or None}``). ``--max-minutes`` without ``--timesteps`` lifts
    the config's ``timesteps`` (:data:`WALL_TIME_ONLY`): a wall-time budget is not
    silently capped by a default step count. Not where a hyperparameter is a schedule
    (``"linear:3.0e-4"``): it decays over ``timesteps``, and a lifted count would hold it
    at its start value."""
    apply_dotted(raw, args.override, "", "-o")
    apply_dotted(raw, args.hp, "hyperparams", "--hp")
    raw["env"] = merge_overrides(raw.get("env") or {}, parse_overrides(args.env))
    for key, value in (("scenario", args.scenario), ("timesteps", args.timesteps),
                       ("seed", args.seed), *counts.items()):
        if value is not None:
            raw[key] = value
    scheduled = any(map(is_schedule, (raw.get("hyperparams") or {}).values()))
    if args.timesteps is None and getattr(args, "max_minutes", None) is not None \
            and not scheduled:
        raw["timesteps"] = WALL_TIME_ONLY
    if args.eval_episodes is not None:
        raw.setdefault("eval", {})["episodes"] = args.eval_episodes


def fresh_config(args: argparse.Namespace, framework: str) -> dict[str, Any]:
    """The validated config of a fresh run from ``baselines.train``'s arguments: the
    ``--config`` file or the shipped one of ``--algo``, then the command-line settings.

    Raises:
        ValueError: no algorithm (SB3), a bad file, setting or scenario override.
    """
    if args.config:
        source = args.config
        raw = dict(read_yaml(source))
    elif args.algo or framework == "rllib":
        source = config_path(args.algo or RLLIB_ALGOS[0], framework)
        raw = dict(read_yaml(source))
    else:
        raise ValueError("algo: pass --algo (or --config, or --run-dir with --resume)")
    if args.algo:
        raw["algo"] = args.algo
    if framework == "sb3":
        if getattr(args, "init_from_expert", False) and not raw.get("bc"):
            raw["bc"] = read_yaml(config_path("bc")).get("bc", {})
        apply_arguments(raw, args, {"n_envs": args.n_envs})
        if getattr(args, "dagger", None) is not None:
            raw.setdefault("bc", {}).setdefault("dagger", {})["rounds"] = args.dagger
    else:
        apply_arguments(raw, args, {"num_env_runners": args.num_env_runners})
    cfg = validate(raw, source, framework)
    cfg["scenario"] = resolve_scenario(cfg["scenario"])
    check_scenario(cfg, source)  # fail early, before training, on overrides that cannot run
    return cfg


def check_scenario(cfg: Mapping[str, Any], source: str) -> None:
    """Build the run's scenario config and, for a generated scenario (``procedural``), draw
    one task, so that a config whose ``env:`` overrides leave the scenario nothing to run
    stops before training with a message naming them.

    Raises:
        ValueError: a bad override, or (procedural) no task passes the rejection rules.
    """
    configs = team_configs(cfg)
    if configs[0].procedural is None:
        return
    try:
        for config in configs:
            make_sim(config, num_envs=1, seed=cfg.get("seed")).reset()
    except ValueError as exc:
        shown = ", ".join(f"{k}={v!r}" for k, v in cfg["env"].items()) or "none"
        raise ValueError(
            f"{source}: scenario {cfg['scenario']!r} cannot run with this config's env "
            f"overrides ({shown}): {exc}. The shipped configs' wide starts "
            "(init_position_noise=0.25) are for the fixed scenarios; for procedural pass e.g. "
            "--set init_position_noise=0.05") from exc


#: Options that change what a run is; refused with --resume.
FRESH_ONLY = ("algo", "config", "scenario", "env", "hp", "override", "seed", "n_envs",
              "init_from_expert", "dagger")


def resume_config(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(config, run.json)`` of the run ``--run-dir`` continues: its ``config.yaml``,
    with the last timestep target (or ``--timesteps``) and ``--eval-episodes``.

    Raises:
        ValueError: no ``--run-dir``, an option that would change the run, or a
            directory that holds no run.
    """
    if not args.run_dir:
        raise ValueError("--resume: pass the --run-dir to continue")
    given = [k for k in FRESH_ONLY if getattr(args, k, None) not in (None, False, [])]
    if given:
        raise ValueError(f"--resume: --{given[0].replace('_', '-')} cannot be changed when "
                         "resuming (the run's config.yaml is used)")
    run = Run(args.run_dir)
    info = run.info()
    cfg = load_config(run.file(CONFIG_COPY), framework_of_run(info))
    cfg["timesteps"] = int(info.get("timesteps", cfg["timesteps"]))  # the last target
    if args.timesteps is not None:
        cfg["timesteps"] = args.timesteps
    if args.eval_episodes is not None:
        cfg["eval"]["episodes"] = args.eval_episodes
    return cfg, info


def default_run_dir(cfg: Mapping[str, Any], init_from_expert: bool = False) -> str:
    """``runs/<algo>[_bc]_<scenario>_s<seed>`` (SB3) or
    ``runs/rllib_<algo>[_per_robot]_<scenario>_s<seed>`` (RLlib)."""
    if cfg.get("framework") == "rllib":
        tag = f"rllib_{cfg['algo']}" + ("_per_robot" if cfg["policies"] == "per_robot" else "")
    else:
        tag = cfg["algo"] + ("_bc" if init_from_expert else "")
    return os.path.join("runs", f"{tag}_{resolve_scenario(cfg['scenario'])}_s{cfg['seed']}")
