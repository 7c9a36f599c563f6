"""Summary statistics of per-episode metrics, for one policy and for a group of training runs.

**One policy** (``n`` episodes): the mean over episodes with a 95% percentile bootstrap
interval of the mean (:func:`scipy.stats.bootstrap`, ``method="percentile"``,
:data:`N_RESAMPLES` resamples, a fixed generator seed so a result file is reproducible).
Every bootstrap mean is a mean of observed episodes, so the interval lies inside
``[min, max]`` of the data and never crosses a physical bound (errors >= 0, the finish
rate in [0, 1], collisions >= 0), which ``mean ± t * std / sqrt(n)`` does for small or
skewed samples. Constant data give a zero-width interval.

**A group** (``k`` training runs of one method, each evaluated on the same ``n``
episodes): the per-run means, their mean and sample standard deviation across runs, and
the interquartile mean (IQM) of the pooled ``k * n`` episode scores,
``scipy.stats.trim_mean(pooled, 0.25)`` (the mean of the middle half; the definition of
Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", NeurIPS 2021, and
their ``rliable`` library). Its 95% interval is a percentile bootstrap over runs, as
rliable's stratified bootstrap for one task: draw ``k`` run indices with replacement,
pool the drawn runs' episodes, take the IQM (:func:`scipy.stats.bootstrap` over the run
index). It measures how much the result depends on which training seeds were drawn. With
``k = 3`` there are only 10 distinct resamples, so the interval is coarse: it shows the
spread between the runs rather than a precise bound.

Values that are undefined for an episode (``None``: ``time_to_finish`` of an unfinished
episode, ``min_obstacle_clearance`` without obstacles) are left out; a statistic of no
values is ``None`` (``n/a`` in tables).

scipy (the ``train`` extra) is imported when a statistic is computed.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from formation_envs.metrics import METRICS

#: Central mass of every interval.
CONFIDENCE = 0.95
#: Bootstrap resamples per interval.
N_RESAMPLES = 5000
#: Seed of the bootstrap's generator (a fixed seed: the same data give the same interval).
BOOTSTRAP_SEED = 0
#: How the intervals of a single policy are computed (for table headers).
INTERVAL_METHOD = (f"95% percentile bootstrap of the mean over episodes "
                   f"(scipy.stats.bootstrap, {N_RESAMPLES} resamples)")
#: How the intervals of a group of runs are computed (for table headers).
GROUP_INTERVAL_METHOD = ("IQM (interquartile mean, scipy.stats.trim_mean 0.25) of the pooled "
                         "episodes of the k runs, 95% percentile bootstrap over runs "
                         "(coarse for few runs: 10 distinct resamples for k = 3)")
#: Proportion cut from each end for the interquartile mean.
IQM_CUT = 0.25


def _scipy_stats() -> Any:
    try:
        import scipy.stats
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("statistics need scipy: pip install 'formation-envs[train]'") from exc
    return scipy.stats


@lru_cache(maxsize=1)
def _generator_keyword() -> str:
    """``rng`` (scipy >= 1.15) or ``random_state`` (older scipy) for ``bootstrap``."""
    params = inspect.signature(_scipy_stats().bootstrap).parameters
    return "rng" if "rng" in params else "random_state"


def values_of(values: Sequence[float | None]) -> np.ndarray:
    """The non-null values as a float array (``None`` entries left out)."""
    return np.asarray([float(v) for v in values if v is not None], dtype=float)


def percentile_bootstrap(data: np.ndarray, statistic: Callable[..., Any],
                         confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
                         seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """``(low, high)`` of :func:`scipy.stats.bootstrap`'s percentile interval of
    ``statistic`` (vectorized: called with resamples along the last axis and ``axis=-1``).

    Args:
        data: ``(n,)`` sample, ``n >= 2``.
        statistic: ``statistic(sample, axis=-1)``.
        confidence: Central mass, in (0, 1).
        n_resamples: Number of resamples.
        seed: Seed of the generator.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: expected a value in (0, 1), got {confidence}")
    res = _scipy_stats().bootstrap(
        (np.asarray(data),), statistic, n_resamples=n_resamples, confidence_level=confidence,
        method="percentile", vectorized=True, axis=-1,
        **{_generator_keyword(): np.random.default_rng(seed)})
    low, high = res.confidence_interval
    return float(low), float(high)


def mean_interval(values: Sequence[float | None]) -> tuple[float, float] | None:
    """95% percentile bootstrap interval of the mean of the non-null values.

    Returns:
        ``(low, high)`` inside ``[min, max]`` of the values (zero width for constant
        values); ``None`` with fewer than two values.
    """
    x = values_of(values)
    if x.size < 2:
        return None
    lo, hi = float(x.min()), float(x.max())
    if lo == hi:
        return lo, hi
    low, high = percentile_bootstrap(x, np.mean)
    # the bootstrap means are means of observed values: clip only the float rounding
    return min(max(low, lo), hi), min(max(high, lo), hi)


def iqm(values: Sequence[float | None]) -> float | None:
    """Interquartile mean, ``scipy.stats.trim_mean(values, 0.25)`` of the non-null values
    (``None`` without values): the mean after cutting ``floor(n / 4)`` values from each end."""
    x = values_of(values)
    if x.size == 0:
        return None
    return float(_scipy_stats().trim_mean(x, IQM_CUT))


def summarize(values: Sequence[float | None]) -> dict:
    """Mean, sample standard deviation and 95% percentile bootstrap interval of the mean
    of the non-null values.

    Args:
        values: Per-episode values; ``None`` entries (e.g. an episode that never
            finished) are left out and reported through ``n``.

    Returns:
        ``{"n", "mean", "std", "ci95_low", "ci95_high", "ci95_halfwidth"}``;
        ``mean`` is ``None`` without values, ``std`` and the interval are ``None``
        with fewer than two values. ``ci95_halfwidth`` is half the interval's width
        (the interval need not be symmetric about the mean).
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
        low, high = mean_interval(xs)
        out.update(std=std, ci95_low=low, ci95_high=high, ci95_halfwidth=0.5 * (high - low))
    return out


def _iqm_of_runs(runs: Sequence[np.ndarray]) -> Callable[..., np.ndarray]:
    """The statistic ``idx -> IQM of the pooled episodes of runs idx`` (vectorized over
    leading axes; each distinct multiset of runs is computed once)."""
    trim_mean = _scipy_stats().trim_mean
    k = len(runs)
    stacked = np.stack(runs) if len({r.size for r in runs}) == 1 else None

    def statistic(idx: np.ndarray, axis: int = -1) -> np.ndarray:
        idx = np.moveaxis(np.asarray(idx), axis, -1).astype(np.intp)
        rows = np.sort(idx.reshape(-1, k), axis=1)  # the IQM depends on the multiset only
        unique, inverse = np.unique(rows, axis=0, return_inverse=True)
        if stacked is not None:  # every run has all episodes: one vectorized call
            scores = trim_mean(stacked[unique].reshape(len(unique), -1), IQM_CUT, axis=-1)
        else:
            scores = np.array([trim_mean(np.concatenate([runs[i] for i in row]), IQM_CUT)
                               for row in unique])
        return scores[np.ravel(inverse)].reshape(idx.shape[:-1])

    return statistic


def iqm_interval(runs: Sequence[Sequence[float | None]]) -> tuple[float, float] | None:
    """95% percentile bootstrap interval of the IQM over runs: resample the runs (with
    replacement), pool their episodes, take the IQM.

    Args:
        runs: Per-run episode values (``None`` left out); runs without values are
            left out of the resampling.

    Returns:
        ``(low, high)``, or ``None`` with fewer than two runs that have values.
    """
    arrays = [x for x in (values_of(r) for r in runs) if x.size]
    if len(arrays) < 2:
        return None
    pooled = np.concatenate(arrays)
    if pooled.min() == pooled.max():
        return float(pooled[0]), float(pooled[0])
    return percentile_bootstrap(np.arange(len(arrays)), _iqm_of_runs(arrays))


def summarize_group(runs: Sequence[Sequence[float | None]]) -> dict[str, Any]:
    """Statistics of one metric over ``k`` runs, each evaluated on the same episodes.

    Args:
        runs: ``k`` sequences of per-episode values (``None``: undefined, left out).

    Returns:
        ``{"n_runs", "n", "run_means", "mean", "std", "iqm", "iqm_ci95_low",
        "iqm_ci95_high"}``: ``n`` counts the pooled non-null values; ``run_means``
        is each run's mean (``None`` for a run without values); ``mean`` and
        ``std`` (sample, ``k - 1``) are over the defined run means (``std`` needs
        two); ``iqm`` is the interquartile mean of the pooled values and the
        interval its bootstrap over runs (:func:`iqm_interval`).
    """
    arrays = [values_of(r) for r in runs]
    run_means = [float(np.mean(x)) if x.size else None for x in arrays]
    defined = [m for m in run_means if m is not None]
    pooled = np.concatenate(arrays) if arrays else np.zeros(0)
    out: dict[str, Any] = {
        "n_runs": len(arrays), "n": int(pooled.size), "run_means": run_means,
        "mean": math.fsum(defined) / len(defined) if defined else None,
        "std": float(np.std(defined, ddof=1)) if len(defined) >= 2 else None,
        "iqm": iqm(pooled), "iqm_ci95_low": None, "iqm_ci95_high": None,
    }
    interval = iqm_interval(arrays)
    if interval is not None:
        out["iqm_ci95_low"], out["iqm_ci95_high"] = interval
    return out


#: Per-episode indicators derived from the metrics, aggregated like them (their mean is a
#: share of episodes): ``name -> definition``.
DERIVED_METRICS: dict[str, str] = {
    "finish_rate": "fraction of episodes that finished [1]",
    "contact_share": "fraction of episodes with any contact: a robot overlapping an obstacle "
                     "or two robots at most a diameter apart (obstacle_collisions or "
                     "collision_violations > 0) [1]",
}
#: The derived indicators where lower is better.
DERIVED_LOWER_IS_BETTER = frozenset({"contact_share"})
#: Every aggregated quantity: the metrics, then :data:`DERIVED_METRICS`.
AGGREGATED: tuple[str, ...] = (*METRICS, *DERIVED_METRICS)


def _contact(ep: Mapping[str, Any]) -> float:
    # files older than collision_violations count obstacle contacts only
    return float((ep.get("obstacle_collisions") or 0) > 0
                 or (ep.get("collision_violations") or 0) > 0)


def metric_values(per_episode: Sequence[Mapping[str, Any]], name: str) -> list[float | None]:
    """One metric over episodes; ``finish_rate`` is 1.0 for a finished episode
    (``time_to_finish`` not null), else 0.0; ``contact_share`` 1.0 for an episode with any
    contact (:data:`DERIVED_METRICS`); a metric an episode lacks is ``None``."""
    if name == "finish_rate":
        return [float(ep["time_to_finish"] is not None) for ep in per_episode]
    if name == "contact_share":
        return [_contact(ep) for ep in per_episode]
    return [ep.get(name) for ep in per_episode]  # absent (a file older than the metric): null


def aggregate(per_episode: Sequence[Mapping[str, float | int | None]]) -> dict[str, dict]:
    """:func:`summarize` of every metric of :data:`formation_envs.metrics.METRICS`
    over episodes (nulls left out), and of :data:`DERIVED_METRICS` (``finish_rate``,
    ``contact_share``: fractions of episodes)."""
    return {name: summarize(metric_values(per_episode, name)) for name in AGGREGATED}


def aggregate_group(runs: Sequence[Sequence[Mapping[str, Any]]]) -> dict[str, dict]:
    """:func:`summarize_group` of every metric and ``finish_rate``.

    Args:
        runs: Each run's per-episode metrics (the ``per_episode`` list of its result
            document), the same episodes (seeds, in order) for every run.

    Raises:
        ValueError: no runs, or runs evaluated on different seeds.
    """
    if not runs:
        raise ValueError("group: expected at least one run")
    seeds = [[ep.get("seed") for ep in run] for run in runs]
    if any(s != seeds[0] for s in seeds[1:]):
        raise ValueError("group: the runs were evaluated on different episodes (seeds)")
    return {name: summarize_group([metric_values(run, name) for run in runs])
            for name in AGGREGATED}
