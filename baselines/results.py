"""Evaluation result files: a versioned JSON schema, written atomically.

A result file (``schema_version`` 1) holds::

    {
      "schema_version": 1,
      "kind": "evaluation",
      "created": "2025-01-01T12:00:00Z",
      "scenario": "triangle",
      "overrides": {"gains": {"gamma": 5}},      # as given (non-finite floats as ".inf")
      "policy": {"spec", "kind", "label", "algo", "model_path", "vecnormalize_path", "run_dir"},
      "episodes": 10, "seed": 0, "seeds": [0, ..., 9], "deterministic": true,
      "scenario_info": {"m", "dt", "max_cycles", "path_length", "n_obstacles"},
      "versions": {"formation_envs", "python", "numpy", ...},
      "metrics_doc": {metric: definition},
      "per_episode": [{"seed": 0, metric: value, ...}, ...],
      "aggregate": {metric: {"n", "mean", "std", "ci95_low", "ci95_high", "ci95_halfwidth"}}
    }

Values that are undefined stay ``null`` (never NaN or inf).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

import formation_envs
from formation_envs.atomic import write_json_atomic
from formation_envs.metrics import METRICS, METRICS_DOC, VIOLATION_METRICS

from .overrides import json_safe
from .policies import PolicyInfo
from .rollout import Rollout
from .stats import summarize

SCHEMA_VERSION = 1
KIND = "evaluation"
#: Top-level keys every result file has.
RESULT_KEYS: tuple[str, ...] = (
    "schema_version", "kind", "created", "scenario", "split", "overrides", "policy", "episodes",
    "seed", "seeds", "deterministic", "scenario_info", "versions", "metrics_doc", "per_episode",
    "aggregate",
)
#: Metrics added after schema version 1 was fixed: a file written before them lacks them
#: and is read with them null (``per_episode``: ``None``; ``aggregate``: no values,
#: ``n = 0``), so tables show ``n/a``; the file itself is not changed.
LATER_METRICS: tuple[str, ...] = VIOLATION_METRICS
#: Keys of each aggregated metric.
AGGREGATE_KEYS: tuple[str, ...] = ("n", "mean", "std", "ci95_low", "ci95_high", "ci95_halfwidth")


def _finite(value: Any) -> Any:
    """Non-finite floats to ``None``, recursively; numpy scalars to Python."""
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def versions() -> dict[str, str]:
    """Versions of the libraries that shape the numbers."""
    out = {"formation_envs": formation_envs.__version__, "python": platform.python_version(),
           "numpy": np.__version__}
    for name in ("stable_baselines3", "sb3_contrib", "torch"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = str(getattr(module, "__version__", "?"))
    return out


def make_result(
    rollout: Rollout,
    policy: PolicyInfo,
    overrides: Mapping[str, Any] | None,
    deterministic: bool = True,
) -> dict[str, Any]:
    """The result document of an evaluation (see the module docstring)."""
    cfg = rollout.config
    per_episode = rollout.metrics()
    return _finite({
        "schema_version": SCHEMA_VERSION,
        "kind": KIND,
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "scenario": cfg.name,
        "split": cfg.split,
        "overrides": json_safe(dict(overrides or {})),
        "policy": policy.to_json(),
        "episodes": len(rollout),
        "seed": int(rollout.seeds[0]),
        "seeds": [int(s) for s in rollout.seeds],
        "deterministic": bool(deterministic),
        "scenario_info": {"m": cfg.m, "dt": cfg.dt, "max_cycles": cfg.max_cycles,
                          "path_length": cfg.path.length, "n_obstacles": cfg.n_obstacles},
        "versions": versions(),
        "metrics_doc": dict(METRICS_DOC),
        "per_episode": per_episode,
        "aggregate": rollout.aggregate(),
    })


def validate_result(data: Any, source: str = "result") -> dict[str, Any]:
    """Check a result document's schema.

    Raises:
        ValueError: wrong version, missing keys or malformed metrics.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a JSON object")
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ValueError(f"{source}: schema_version {version!r} is not supported "
                         f"(expected {SCHEMA_VERSION})")
    data.setdefault("split", "train")  # files written before splits existed: nominal conditions
    missing = [k for k in RESULT_KEYS if k not in data]
    if missing:
        raise ValueError(f"{source}: missing keys {', '.join(missing)}")
    if not isinstance(data["aggregate"], dict) or not isinstance(data["per_episode"], list):
        raise ValueError(f"{source}: aggregate must be an object and per_episode a list")
    for name in LATER_METRICS:  # files written before these metrics existed: null
        if name not in data["aggregate"] and all(
                isinstance(ep, dict) and name not in ep for ep in data["per_episode"]):
            data["aggregate"][name] = summarize([])
            for ep in data["per_episode"]:
                ep[name] = None
    for name in METRICS:
        agg = data["aggregate"].get(name)
        if not isinstance(agg, dict) or any(k not in agg for k in AGGREGATE_KEYS):
            raise ValueError(f"{source}: aggregate.{name} is missing or malformed")
    for i, ep in enumerate(data["per_episode"]):
        if not isinstance(ep, dict) or any(k not in ep for k in ("seed", *METRICS)):
            raise ValueError(f"{source}: per_episode[{i}] is missing metrics")
    return data


def write_result(path: str | os.PathLike[str], result: Mapping[str, Any]) -> None:
    """Write a result document atomically (temp file, then rename)."""
    write_json_atomic(path, validate_result(dict(result), os.fspath(path)))


def load_result(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a result file.

    Raises:
        ValueError: missing, unreadable or not a result file of this schema.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise ValueError(f"result: no such file {path!r}") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"result: cannot read {path!r} ({exc})") from exc
    return validate_result(data, path)
