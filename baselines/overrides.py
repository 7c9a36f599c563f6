"""Scenario resolution and ``--set key=value`` config overrides.

``--set gains.gamma=5 --set dt=0.02 --set obstacles=[[1,0,0.2]]`` becomes
``{"gains": {"gamma": 5}, "dt": 0.02, "obstacles": [[1, 0, 0.2]]}``, the keyword
overrides of :func:`formation_envs.scenarios.get`. Values are parsed with
``yaml.safe_load`` (so ``.inf``, lists and booleans work); the config layer
validates keys and values and names the dotted field in its error message.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from formation_envs import env_id, scenarios
from formation_envs.config import ScenarioConfig


def resolve_scenario(name: str) -> str:
    """The scenario name for a name or a Gymnasium ID.

    ``"triangle"`` and ``"FormationEnvs/Triangle-v1"`` both give ``"triangle"``.

    Raises:
        ValueError: neither a scenario name nor a registered ID.
    """
    if not isinstance(name, str):
        raise ValueError(f"scenario: expected a name or a Gymnasium ID, got {name!r}")
    available = scenarios.names()
    if name in available:
        return name
    by_id = {env_id(n): n for n in available}
    if name in by_id:
        return by_id[name]
    raise ValueError(
        f"scenario: unknown name {name!r}; available: {', '.join(available)} "
        f"(or their Gymnasium IDs, e.g. {env_id(available[0])})"
    )


def parse_value(text: str, key: str = "value") -> Any:
    """A YAML scalar, list or mapping from ``text`` (``"5"`` -> 5, ``".inf"`` -> inf).

    Raises:
        ValueError: ``text`` is not valid YAML (message starts with ``key``).
    """
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        reason = str(exc).splitlines()[0]
        raise ValueError(f"{key}: cannot parse value {text!r} ({reason})") from exc


def merge_dotted(target: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``target[a][b][c] = value`` for ``dotted = "a.b.c"`` (creating dicts).

    Raises:
        ValueError: empty key parts, or a key set both as a value and as a group.
    """
    parts = dotted.split(".")
    if any(not p.strip() for p in parts):
        raise ValueError(f"{dotted}: empty key part in override")
    node = target
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ValueError(f"{'.'.join(parts[:i + 1])}: set both as a value and as a group")
        node = child
    old = node.get(parts[-1])
    if isinstance(old, dict) and old:
        if not isinstance(value, Mapping):
            raise ValueError(f"{dotted}: set both as a value and as a group")
        for k, v in value.items():
            merge_dotted(old, str(k), v)
        return
    node[parts[-1]] = value


def parse_overrides(items: Sequence[str] | None) -> dict[str, Any]:
    """Nested keyword overrides from ``["key=value", "group.key=value", ...]``.

    Raises:
        ValueError: an item without ``=``, an empty key, or unparseable YAML.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set: expected key=value, got {item!r}")
        merge_dotted(out, key, parse_value(text, key))
    return out


def merge_overrides(*layers: Mapping[str, Any] | None) -> dict[str, Any]:
    """Deep-merge override dicts; later layers win key by key."""
    out: dict[str, Any] = {}

    def put(dst: dict[str, Any], src: Mapping[str, Any]) -> None:
        for k, v in src.items():
            if isinstance(v, Mapping) and isinstance(dst.get(k), dict):
                put(dst[k], v)
            else:
                dst[k] = copy.deepcopy(dict(v) if isinstance(v, Mapping) else v)

    for layer in layers:
        if layer:
            put(out, layer)
    return out


def make_config(scenario: str, overrides: Mapping[str, Any] | None = None) -> ScenarioConfig:
    """The validated config of ``scenario`` (name or Gymnasium ID) with overrides applied.

    Raises:
        ValueError: unknown scenario, unknown key or invalid value.
    """
    return scenarios.get(resolve_scenario(scenario), **dict(overrides or {}))


def json_safe(value: Any) -> Any:
    """``value`` with tuples as lists and non-finite floats as YAML strings (``".inf"``).

    Used to store overrides in JSON files (which cannot hold inf/NaN) so that
    :func:`parse_value` reads them back.
    """
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return json_safe(value.item())
    return value


def from_json_safe(value: Any) -> Any:
    """Inverse of :func:`json_safe` for the non-finite strings."""
    if isinstance(value, dict):
        return {k: from_json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_json_safe(v) for v in value]
    if value in (".inf", "-.inf", ".nan"):
        return float(yaml.safe_load(value))
    return value
