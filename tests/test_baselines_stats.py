"""baselines.stats: percentile bootstrap intervals of a mean stay inside the data and agree
with the normal approximation for large samples; the IQM of a group of runs is the
interquartile mean of their pooled episodes, with a bootstrap over runs (not episodes)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.stats import trim_mean

from baselines.stats import (
    aggregate_group,
    iqm,
    iqm_interval,
    mean_interval,
    summarize,
    summarize_group,
)
from formation_envs.metrics import METRICS

SAMPLES = {
    "normal": np.random.default_rng(0).normal(3.0, 2.0, size=20),
    "exponential": np.random.default_rng(1).exponential(0.05, size=7),
    "outlier": np.array([0.0, 0.0, 0.0, 0.0, 10.0]),  # mean - t*s/sqrt(n) < 0 here
    "two": np.array([0.2, 0.9]),
    "finish": np.array([1.0, 1.0, 0.0]),
}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_mean_interval_contains_the_mean_and_stays_inside_the_data(name):
    x = SAMPLES[name]
    low, high = mean_interval(list(x))
    assert x.min() <= low <= x.mean() <= high <= x.max()
    assert low < high


def test_non_negative_data_give_a_non_negative_interval():
    x = SAMPLES["outlier"]
    # the Student-t interval of this sample crosses zero (t_{0.975,4} = 2.776, NIST table)
    assert x.mean() - 2.776 * x.std(ddof=1) / math.sqrt(x.size) < 0
    s = summarize(list(x))
    assert s["ci95_low"] >= 0.0 and s["ci95_high"] <= 10.0
    finish = summarize([1.0, 1.0, 0.0])
    assert 0.0 <= finish["ci95_low"] <= finish["ci95_high"] <= 1.0


def test_constant_data_give_a_zero_width_interval():
    for value in (0.0, 0.05142, 349.0):
        s = summarize([value] * 6)
        assert s["ci95_low"] == s["ci95_high"] == s["mean"] == value
        assert s["ci95_halfwidth"] == 0.0 and s["std"] == 0.0


def test_large_sample_interval_matches_the_normal_approximation():
    # central limit theorem: for n = 400 the bootstrap interval of the mean is close to
    # mean +- 1.96 s / sqrt(n)
    x = np.random.default_rng(3).normal(0.0, 1.0, size=400)
    low, high = mean_interval(list(x))
    half = 1.959964 * x.std(ddof=1) / math.sqrt(x.size)
    assert 0.5 * (high - low) == pytest.approx(half, rel=0.1)
    assert 0.5 * (high + low) == pytest.approx(x.mean(), abs=0.1 * half)


def test_summarize_mean_std_and_nulls():
    s = summarize([1.0, 2.0, 3.0, None])
    assert s["n"] == 3 and s["mean"] == 2.0 and s["std"] == 1.0
    assert 1.0 <= s["ci95_low"] <= 2.0 <= s["ci95_high"] <= 3.0
    assert s["ci95_halfwidth"] == pytest.approx(0.5 * (s["ci95_high"] - s["ci95_low"]))
    one = summarize([5.0])
    assert one["mean"] == 5.0 and one["std"] is None and one["ci95_low"] is None
    empty = summarize([None, None])
    assert empty == {"n": 0, "mean": None, "std": None, "ci95_low": None, "ci95_high": None,
                     "ci95_halfwidth": None}
    assert summarize([2.0, 1.0]) == summarize([2.0, 1.0])  # fixed generator: reproducible


def test_iqm_by_hand_and_by_scipy():
    runs = [[1.0, 2.0, 3.0, 100.0], [4.0, 5.0, 6.0, -50.0], [7.0, 8.0, 9.0, 10.0]]
    pooled = sorted(itertools.chain(*runs))  # -50, 1, 2, ..., 10, 100
    middle = pooled[3:9]  # 12 values: cut floor(12 / 4) = 3 from each end -> 3..8
    assert middle == [3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    g = summarize_group(runs)
    assert g["iqm"] == 5.5 == iqm(pooled) == pytest.approx(trim_mean(pooled, 0.25))
    assert g["iqm_ci95_low"] <= g["iqm"] <= g["iqm_ci95_high"]


def test_group_interval_resamples_runs_not_episodes():
    # three well separated runs: each "all draws from one run" multiset has probability
    # 1/27 > 2.5%, so the percentile interval runs from the IQM of the lowest run alone to
    # that of the highest run alone; resampling episodes would give a much narrower one
    rng = np.random.default_rng(4)
    runs = [list(rng.normal(mu, 0.1, size=8)) for mu in (0.0, 10.0, 20.0)]
    lo, hi = iqm_interval(runs)
    assert lo == pytest.approx(trim_mean(runs[0] * 3, 0.25))
    assert hi == pytest.approx(trim_mean(runs[2] * 3, 0.25))
    every = [trim_mean(np.concatenate([runs[i] for i in pick]), 0.25)
             for pick in itertools.combinations_with_replacement(range(3), 3)]
    assert len(every) == 10 and min(every) <= lo < hi <= max(every)
    assert lo <= iqm(np.concatenate(runs)) <= hi
    assert iqm_interval(runs[:1]) is None  # one run: no spread between runs to measure
    assert iqm_interval([[1.0, 1.0]] * 3) == (1.0, 1.0)


def _episode(seed, rng, finished):
    ep = {name: float(rng.uniform(0.0, 1.0)) for name in METRICS}
    ep.update(seed=seed, time_to_finish=float(rng.uniform(10, 20)) if finished else None,
              min_obstacle_clearance=None, obstacle_collisions=int(rng.integers(0, 3)),
              steps=100)
    return ep


def test_group_aggregation_of_result_documents_matches_numpy():
    rng = np.random.default_rng(5)
    finished = [[True, True, False, True], [True, False, False, False], [False] * 4]
    runs = [[_episode(100 + j, rng, f) for j, f in enumerate(fin)] for fin in finished]
    agg = aggregate_group(runs)
    assert set(agg) == {*METRICS, "finish_rate", "contact_share"}
    for name in ("return", "mean_tracking_error", "obstacle_collisions"):
        values = np.array([[ep[name] for ep in run] for run in runs], dtype=float)
        g = agg[name]
        np.testing.assert_allclose(g["run_means"], values.mean(axis=1), rtol=1e-12)
        assert g["mean"] == pytest.approx(values.mean(axis=1).mean(), rel=1e-12)
        assert g["std"] == pytest.approx(values.mean(axis=1).std(ddof=1), rel=1e-12)
        assert g["iqm"] == pytest.approx(trim_mean(values.ravel(), 0.25), rel=1e-12)
        assert values.min() <= g["iqm_ci95_low"] <= g["iqm_ci95_high"] <= values.max()
        assert g["n_runs"] == 3 and g["n"] == 12
    # undefined values are left out: the finished episodes only; a run without any has none
    t = agg["time_to_finish"]
    done = [[ep["time_to_finish"] for ep in run if ep["time_to_finish"] is not None]
            for run in runs]
    assert t["n"] == 4 and t["run_means"][2] is None
    assert t["run_means"][:2] == pytest.approx([np.mean(done[0]), np.mean(done[1])])
    assert t["iqm"] == pytest.approx(trim_mean(done[0] + done[1], 0.25))
    assert agg["finish_rate"]["run_means"] == pytest.approx([0.75, 0.25, 0.0])
    # the share of episodes with any contact (obstacle or robot), counted by hand
    contact = [np.mean([(ep["obstacle_collisions"] > 0) or (ep["collision_violations"] > 0)
                        for ep in run]) for run in runs]
    assert agg["contact_share"]["run_means"] == pytest.approx(contact)
    clearance = agg["min_obstacle_clearance"]
    assert clearance["iqm"] is None and clearance["mean"] is None and clearance["n"] == 0
    assert clearance["iqm_ci95_low"] is None and clearance["run_means"] == [None] * 3


def test_group_runs_must_share_their_episodes():
    rng = np.random.default_rng(6)
    a = [_episode(s, rng, True) for s in (1, 2)]
    b = [_episode(s, rng, True) for s in (3, 4)]
    with pytest.raises(ValueError, match="different episodes"):
        aggregate_group([a, b])
