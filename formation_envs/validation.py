"""Validation helpers shared by every configuration object.

Every check raises :class:`ValueError` whose message starts with the field's
dotted name (``"gains.gamma"``) and states the allowed range, so that a bad
configuration is refused where it is built and never reaches numpy.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def real(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    allow_inf: bool = False,
) -> float:
    """Return ``value`` as a float after checking type, finiteness and range.

    Args:
        name: Dotted field name used in the error message.
        value: The candidate value (any real number; bools are refused).
        low, high: Optional bounds.
        low_inclusive, high_inclusive: Whether the bounds themselves are allowed.
        allow_inf: Accept ``+inf`` (used for "no limit" fields).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a real number, got {_describe(value)}")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
        allowed = "a finite number or +inf" if allow_inf else "a finite number"
        raise ValueError(f"{name}: expected {allowed}, got {x}")
    lo_ok = low is None or (x >= low if low_inclusive else x > low)
    hi_ok = high is None or (x <= high if high_inclusive else x < high)
    if not (lo_ok and hi_ok):
        lo = "-inf" if low is None else f"{low:g}"
        hi = ("+inf" if allow_inf else "inf") if high is None else f"{high:g}"
        lb = "[" if low_inclusive and low is not None else "("
        hb = "]" if high_inclusive and high is not None else ")"
        raise ValueError(f"{name}: must lie in {lb}{lo}, {hi}{hb}, got {x:g}")
    return x


def positive(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """A real number > 0."""
    return real(name, value, low=0.0, low_inclusive=False, allow_inf=allow_inf)


def nonnegative(name: str, value: Any) -> float:
    """A finite real number >= 0."""
    return real(name, value, low=0.0)


def integer(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """An integer (bools refused; numpy integers accepted) within ``[low, high]``.

    The one integer check of the package and of ``baselines``: the message names the field
    and the allowed range (``expected an integer >= 1, got 0``).
    """
    if high is None:
        want = "an integer" if low is None else f"an integer >= {low}"
    else:
        want = f"an integer in [{'-inf' if low is None else low}, {high}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}: expected {want}, got {_describe(value)}")
    n = int(value)
    if (low is not None and n < low) or (high is not None and n > high):
        raise ValueError(f"{name}: expected {want}, got {n}")
    return n


def boolean(name: str, value: Any) -> bool:
    """A bool (numpy bools accepted)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected True or False, got {_describe(value)}")
    return bool(value)


def choice(name: str, value: Any, options: Sequence[str]) -> str:
    """One string out of ``options``."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name}: must be one of {list(options)}, got {_describe(value)}")
    return value


def array(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    *,
    finite: bool = True,
) -> np.ndarray:
    """Return ``value`` as a float64 array of the given shape.

    ``None`` in ``shape`` matches any length on that axis. Strings, ragged
    nestings and non-numeric entries are refused with a message naming the
    field and the expected shape.
    """
    expected = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name}: expected an array of shape {expected}, got a string")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name}: expected a numeric array of shape {expected}, got {_describe(value)}"
        ) from exc
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=False)
    ):
        raise ValueError(f"{name}: expected shape {expected}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: every entry must be finite, got {_describe(value)}")
    return arr


def as_tuple(arr: np.ndarray) -> tuple:
    """Nested tuple of Python floats (hashable, immutable storage for configs)."""
    return tuple(map(float, arr)) if arr.ndim == 1 else tuple(as_tuple(row) for row in arr)


FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def as_float(x: Any) -> np.ndarray:
    """``x`` as a float array, keeping float32/float64 and converting anything else to float64."""
    arr = np.asarray(x)
    return arr if arr.dtype in FLOAT_DTYPES else arr.astype(np.float64)
