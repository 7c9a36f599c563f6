"""results/condition_causes.py: its cases take the test split apart condition by condition.

Oracle: the scenarios' own splits. Every "train, test X" case together is the test split,
every "test, train X" case together is the train split, and each case differs from its
split in its own fields only.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import pathlib

import pytest

from baselines.overrides import make_config
from formation_envs import scenarios

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "results" / "condition_causes.py"
spec = importlib.util.spec_from_file_location("condition_causes", SCRIPT)
causes = importlib.util.module_from_spec(spec)
spec.loader.exec_module(causes)

FIXED = [n for n in scenarios.names() if n != "procedural"]


def _merged(cases, split):
    out = {}
    for _, case_split, overrides in cases:
        if case_split == split and overrides:
            out.update(overrides)
    return out


@pytest.mark.parametrize("name", FIXED)
def test_conditions_rebuild_the_other_split(name):
    cases = causes.cases(name)
    assert [c[0] for c in cases[:2]] == ["train split", "test split"]
    # the configs record their split's name; everything else must match
    built = make_config(name, {**_merged(cases, "train"), "split": "train"})
    assert dataclasses.replace(built, split="test") == scenarios.get(name, split="test")
    built = make_config(name, {**_merged(cases, "test"), "split": "test"})
    assert dataclasses.replace(built, split="train") == scenarios.get(name, split="train")


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle"])
def test_each_case_changes_its_own_fields(name):
    base = {"train": scenarios.get(name), "test": scenarios.get(name, split="test")}
    for label, split, overrides in causes.cases(name)[2:]:
        config = make_config(name, {**overrides, "split": split})
        changed = {f for f in type(config).__dataclass_fields__
                   if getattr(config, f) != getattr(base[split], f)}
        assert changed == set(overrides), label
