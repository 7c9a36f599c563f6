"""results/condition_causes.py: its cases take the test split apart condition by condition.

Oracle: the scenarios' own splits. Every "train, test X" case together is the test split,
every "test, train X" case together is the train split, and each case differs from its
split in its own fields only.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import pathlib

import numpy as np
import pytest

from baselines.overrides import make_config
from formation_envs import procedural, scenarios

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


def test_procedural_cases_split_the_test_conditions_from_the_drawn_ranges():
    """procedural: the "test, train X" cases together take every held-out condition back
    to the train split's value on the test split (its drawn ranges stay the test split's),
    and the "train, test X" cases together add them to the train split."""
    cases = causes.cases("procedural")
    train, test = scenarios.get("procedural"), scenarios.get("procedural", split="test")
    conditions = ("init_position_noise", "init_heading_noise", "noise", "disturbance")
    built = make_config("procedural", {**_merged(cases, "test"), "split": "test"})
    assert built == dataclasses.replace(test, **{k: getattr(train, k) for k in conditions})
    added = {k: v for k, v in _merged(cases, "train").items() if k != "procedural"}
    built = make_config("procedural", {**added, "split": "train"})
    assert built == dataclasses.replace(train, **{k: getattr(test, k) for k in conditions})


@pytest.mark.parametrize("name", ["spacing", "curvature", "obstacle_radius"])
def test_procedural_range_cases_draw_from_the_test_range(name):
    """A "train, test <range>" case draws train-split tasks whose spacing, measured path
    curvature or obstacle radii lie in the test split's range, the other two in the train
    split's (the drawn task parameters, procedural.draw_task)."""
    label = f"train, test {name.replace('_', ' ')}"
    (overrides,) = [o for lab, _, o in causes.cases("procedural") if lab == label]
    config = make_config("procedural", {**overrides, "split": "train"})
    assert config.split == "train"
    train, test = config.procedural.train, scenarios.get("procedural", split="test").procedural.test
    assert getattr(train, name) == getattr(test, name)
    rng = np.random.default_rng(7)
    drawn = [procedural.draw_task(config, rng)[1] for _ in range(12)]
    values = {"spacing": [d.spacing for d in drawn],
              "curvature": [d.curvature for d in drawn],
              "obstacle_radius": [r for d in drawn for r in d.obstacle_radii]}
    scales = scenarios.get("procedural").procedural.train
    for field, got in values.items():
        low, high = getattr(test if field == name else scales, field)
        if field == "curvature":  # measured on the sampled path: within a small tolerance
            low, high = low * 0.97, high * 1.03
        assert got and all(low <= v <= high for v in got), (field, got)


def test_a_case_without_drawable_tasks_gets_a_row_that_says_why():
    """A case whose draws the rejection rules all refuse (nine robots at the train split's
    spacing, starts spread as widely as the test split's: the robots mostly start too close)
    is a row naming the last try's rule, and the table goes on; a drawable case is a row of
    numbers."""
    base = {"procedural": {"m": 9}}
    by_label = {lab: (split, o) for lab, split, o in causes.cases("procedural", base)}
    split, overrides = by_label["train, test starts"]
    row = causes.case_row("expert", "procedural", "train, test starts", split,
                          causes.merge_overrides(base, overrides), episodes=2, seed=1000)
    assert row.startswith("| train, test starts | not drawn: procedural: no task passed")
    assert "(last: " in row  # the rule that refused the last try (the draws are unseeded)
    split, overrides = by_label["train split"]
    row = causes.case_row("expert", "procedural", "train split", split,
                          causes.merge_overrides(base, overrides), episodes=2, seed=1000)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[0] == "train split" and all(float(c) >= 0.0 for c in cells[1:4])
