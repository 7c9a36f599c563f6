"""Summary statistics of per-episode metrics: mean, sample std and a Student-t 95% CI.

scipy is not a dependency, so the t quantile is computed here from the exact
Student-t distribution function for integer degrees of freedom
(Abramowitz & Stegun 26.7.3-4) and inverted by bisection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import lru_cache

from formation_envs.metrics import METRICS

#: Degrees of freedom above which a Cornish-Fisher expansion of the normal quantile is
#: used instead of the exact series (error < 1e-9 there).
_EXPANSION_DF = 1000


def t_two_sided_mass(t: float, df: int) -> float:
    """``P(|T| < t)`` for Student's t with ``df`` degrees of freedom (``t >= 0``).

    Args:
        t: Non-negative threshold.
        df: Degrees of freedom, an integer >= 1.
    """
    if df < 1:
        raise ValueError(f"df: expected an integer >= 1, got {df}")
    theta = math.atan(t / math.sqrt(df))
    s, c = math.sin(theta), math.cos(theta)
    c2 = c * c
    if df % 2 == 1:
        total, term = 0.0, c
        for j in range(1, (df - 1) // 2 + 1):  # cos + 2/3 cos^3 + (2*4)/(3*5) cos^5 ...
            total += term
            term *= c2 * (2 * j) / (2 * j + 1)
        return (2.0 / math.pi) * (theta + s * total) if df > 1 else 2.0 * theta / math.pi
    total, term = 0.0, 1.0
    for j in range(1, df // 2 + 1):  # 1 + 1/2 cos^2 + (1*3)/(2*4) cos^4 ...
        total += term
        term *= c2 * (2 * j - 1) / (2 * j)
    return s * total


def _normal_quantile(p: float) -> float:
    """Standard normal quantile by bisection on ``erf`` (p in (0, 1))."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@lru_cache(maxsize=256)
def t_quantile(confidence: float, df: int) -> float:
    """Two-sided critical value ``t`` with ``P(|T| < t) = confidence``.

    ``t_quantile(0.95, 9) = 2.262...``; the value the 95% CI multiplies the
    standard error by.

    Args:
        confidence: Central probability mass, in (0, 1).
        df: Degrees of freedom, an integer >= 1.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: expected a value in (0, 1), got {confidence}")
    if df > _EXPANSION_DF:
        z = _normal_quantile(0.5 + 0.5 * confidence)
        return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
    lo, hi = 0.0, 1.0
    while t_two_sided_mass(hi, df) < confidence:
        hi *= 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if t_two_sided_mass(mid, df) < confidence:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def summarize(values: Sequence[float | None]) -> dict:
    """Mean, sample standard deviation and 95% t confidence interval of the non-null values.

    Args:
        values: Per-episode values; ``None`` entries (e.g. an episode that never
            finished) are left out and reported through ``n``.

    Returns:
        ``{"n", "mean", "std", "ci95_low", "ci95_high", "ci95_halfwidth"}``;
        ``mean`` is ``None`` without values, ``std`` and the interval are
        ``None`` with fewer than two values.
    """
    xs = [float(v) for v in values if v is not None]
    n = len(xs)
    out: dict = {"n": n, "mean": None, "std": None, "ci95_low": None, "ci95_high": None,
                 "ci95_halfwidth": None}
    if n == 0:
        return out
    mean = math.fsum(xs) / n
    out["mean"] = mean
    if n >= 2:
        std = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
        half = t_quantile(0.95, n - 1) * std / math.sqrt(n)
        out.update(std=std, ci95_low=mean - half, ci95_high=mean + half, ci95_halfwidth=half)
    return out


def aggregate(per_episode: Sequence[Mapping[str, float | int | None]]) -> dict[str, dict]:
    """Mean, std and 95% t-interval of every metric of
    :data:`formation_envs.metrics.METRICS` over episodes (nulls left out).

    Besides the metrics, ``finish_rate`` summarises the fraction of episodes
    that finished (``time_to_finish`` not null).
    """
    out = {name: summarize([ep[name] for ep in per_episode]) for name in METRICS}
    out["finish_rate"] = summarize([float(ep["time_to_finish"] is not None) for ep in per_episode])
    return out
