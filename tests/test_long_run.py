"""A short version of benchmarks/long_run.py: no NaN/inf anywhere, episodes reset."""

from __future__ import annotations

import importlib.util
import pathlib

import pytest

SPEC = importlib.util.spec_from_file_location(
    "long_run", pathlib.Path(__file__).parents[1] / "benchmarks" / "long_run.py")
long_run = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(long_run)


@pytest.mark.parametrize("policy", ["random", "expert"])
def test_long_run_has_no_nonfinite_values(policy):
    result = long_run.long_run(policy, agent_steps=2e5, batch=64, max_cycles=60)
    assert result["agent_steps"] >= 2e5
    assert result["nonfinite"] == 0
    assert result["episodes_ended"] > 0


@pytest.mark.slow
def test_long_run_ten_million_agent_steps():
    for policy in ("random", "expert"):
        result = long_run.long_run(policy, agent_steps=1e7, batch=512)
        assert result["nonfinite"] == 0 and result["agent_steps"] >= 1e7
