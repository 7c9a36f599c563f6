"""baselines.stats: the Student-t quantile against published tables, and summaries."""

from __future__ import annotations

import math

import pytest

from baselines.stats import summarize, t_quantile, t_two_sided_mass

# two-sided 95% critical values (e.g. NIST/SEMATECH e-Handbook, table 1.3.6.7.2)
T_TABLE = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 9: 2.262, 10: 2.228,
           19: 2.093, 29: 2.045, 30: 2.042, 60: 2.000, 100: 1.984, 1000: 1.962}


@pytest.mark.parametrize("df,expected", sorted(T_TABLE.items()))
def test_t_quantile_matches_tables(df, expected):
    assert t_quantile(0.95, df) == pytest.approx(expected, abs=6e-4)


def test_t_quantile_other_levels_and_limits():
    assert t_quantile(0.99, 9) == pytest.approx(3.250, abs=1e-3)
    assert t_quantile(0.90, 4) == pytest.approx(2.132, abs=1e-3)
    # large df: continuous across the switch to the expansion, tends to the normal 1.95996
    assert abs(t_quantile(0.95, 1000) - t_quantile(0.95, 1001)) < 1e-5
    assert t_quantile(0.95, 10**7) == pytest.approx(1.959964, abs=1e-5)
    # the distribution function is a distribution function
    assert t_two_sided_mass(0.0, 3) == 0.0
    assert t_two_sided_mass(1e6, 4) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="confidence"):
        t_quantile(1.0, 3)
    with pytest.raises(ValueError, match="df"):
        t_two_sided_mass(1.0, 0)


def test_summarize_mean_std_interval_and_nulls():
    s = summarize([1.0, 2.0, 3.0, None])
    assert s["n"] == 3 and s["mean"] == 2.0 and s["std"] == 1.0
    half = 4.303 / math.sqrt(3)
    assert s["ci95_halfwidth"] == pytest.approx(half, abs=1e-3)
    assert s["ci95_low"] == pytest.approx(2.0 - half, abs=1e-3)
    one = summarize([5.0])
    assert one["mean"] == 5.0 and one["std"] is None and one["ci95_low"] is None
    empty = summarize([None, None])
    assert empty == {"n": 0, "mean": None, "std": None, "ci95_low": None, "ci95_high": None,
                     "ci95_halfwidth": None}
