"""Dict displays with constant keys, generated once per key set.

A view's step hands out several small dicts whose keys never change: observations and
rewards by agent, each agent's flat info. ``dict(zip(keys, values))`` inserts key by key
and grows the table as it goes; a display with constant keys (``{"robot_0": v[0],
...}``) builds the dict at its final size in one go (CPython's ``BUILD_CONST_KEY_MAP``).
The functions here write such a display once for a key set, as :mod:`dataclasses`
writes ``__init__``, so a step pays only for the values: about half the time of
``dict(zip(...))`` for three agents, 20 % less than copying and updating a template for
an info of 17 entries. Keys are the package's own (agent names, info keys), written
with ``repr``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def _compile(source: str) -> Callable[..., Any]:
    return eval(source, {"__builtins__": {}})  # a lambda over the package's own keys


def positional_dict(keys: Sequence[Any]) -> Callable[[Sequence[Any]], dict[Any, Any]]:
    """``f(values) -> {keys[0]: values[0], keys[1]: values[1], ...}``."""
    entries = ", ".join(f"{key!r}: v[{i}]" for i, key in enumerate(keys))
    return _compile(f"lambda v: {{{entries}}}")


def column_dict(keys: Sequence[Any], column: int) -> Callable[[Sequence[Sequence[Any]]], dict[Any, Any]]:
    """``f(rows) -> {keys[0]: rows[0][column], keys[1]: rows[1][column], ...}``."""
    entries = ", ".join(f"{key!r}: v[{i}][{int(column)}]" for i, key in enumerate(keys))
    return _compile(f"lambda v: {{{entries}}}")


def nested_dict(outer: Sequence[Any], inner: Sequence[Any], shared: Sequence[Any]
                ) -> Callable[..., dict[Any, dict[Any, Any]]]:
    """``f(rows, *shared_values) -> {outer[i]: {inner key: value}}``.

    ``rows[i][k]`` is the value of the ``k``-th inner key that is not in ``shared``, for
    ``outer[i]``; the keys in ``shared`` take the extra arguments, in ``shared``'s order,
    and are the same for every ``outer[i]``. The inner dicts keep ``inner``'s key order.
    """
    if len(set(shared) - set(inner)):
        raise ValueError(f"shared: keys {sorted(map(str, set(shared) - set(inner)))} are not "
                         "inner keys")
    shared = list(shared)

    def entries(row: str) -> str:
        columns = iter(range(len(inner)))
        return ", ".join(f"{key!r}: s{shared.index(key)}" if key in shared
                         else f"{key!r}: {row}[{next(columns)}]" for key in inner)

    shared_args = "".join(f", s{j}" for j in range(len(shared)))
    rows = ", ".join(f"{key!r}: {{{entries(f'rows[{i}]')}}}" for i, key in enumerate(outer))
    return _compile(f"lambda rows{shared_args}: {{{rows}}}")
