"""Which test-split condition costs a policy its tracking, or brings it into contact.

``python results/condition_causes.py --scenario triangle expert RUN_DIR [RUN_DIR ...]``
evaluates each policy (a run directory, or ``expert`` / ``random``) on the results' episodes
(seeds 1000-1019) in these cases:

* the train split and the test split;
* the test split with one of its conditions taken back to the train split's value (the
  start spread, the sensor and actuation noise, the drift, the path's perturbation);
* the train split with one of the test split's conditions added.

The conditions are the scenario's own (:func:`formation_envs.scenarios.test_conditions`:
:data:`~formation_envs.config.TEST_CONDITIONS` and its path perturbation), so the cases
change with the scenario. ``procedural`` draws its test split from ranges that may not
overlap the train split's (formation spacing, path curvature, obstacle radius): each of
them is only added to the train split (its test range moved just above, out of the way),
never taken back from the test split. ``--set KEY=VALUE`` applies to every case (say
``procedural.m=9``, or the barrier certificate). Per case it prints the tail tracking
error (mean and largest over the episodes) [m], the share of episodes with a contact (an
obstacle or another robot, as the results' tables count it), the smallest obstacle
clearance [m] and, with ``--show K``, that of the first K episodes and the robot that had
it.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from typing import Any

import numpy as np

from baselines.overrides import make_config, merge_overrides, parse_overrides
from baselines.policies import load_actor, policy_config
from baselines.rollout import run_episodes
from baselines.stats import metric_values
from formation_envs import scenarios
from formation_envs.config import RANGE_LIMITS, TEST_CONDITIONS, ScenarioConfig
from formation_envs.procedural import TaskRejectedError

#: Names of the test conditions in the table (the config field they set); the start
#: spread and headings go together as "starts".
LABELS = {"noise": "noise", "disturbance": "drift", "path": "path perturbation"}


def _value_of(config: ScenarioConfig, key: str, test_value: Any) -> Any:
    """``config``'s value of the condition ``key``, in the form of its test-split override."""
    value = getattr(config, key)
    if isinstance(test_value, Mapping):  # a group (noise, path): the overridden fields only
        return {field: getattr(value, field) for field in test_value}
    return value


def _procedural_geometry(train: ScenarioConfig) -> list[tuple[str, str, dict[str, Any]]]:
    """``procedural``'s "train, test X" cases for its drawn ranges: the train split drawing X
    from the test split's range, the test range moved just above it (the splits' ranges
    may not overlap; the test split is not drawn in these cases)."""
    spec = train.procedural
    out = []
    for name in RANGE_LIMITS:
        low, high = getattr(spec.test, name)
        step = 0.01 * max(high, 1.0)
        out.append((f"train, test {name.replace('_', ' ')}", "train", {"procedural": {
            "train": {name: (low, high)}, "test": {name: (high + step, high + 2 * step)}}}))
    return out


def cases(scenario: str, base: Mapping[str, Any] | None = None
          ) -> list[tuple[str, str, dict[str, Any]]]:
    """``(label, split, overrides)``: both splits, the test split without each of its
    conditions, the train split with each of them (start headings and spread together);
    for ``procedural`` also the train split with each of its test split's ranges. ``base``:
    overrides under every case (not part of the returned ones)."""
    procedural = scenario == "procedural"
    conditions = dict(TEST_CONDITIONS) if procedural else scenarios.test_conditions(scenario)
    train = make_config(scenario, base)
    groups: list[tuple[str, tuple[str, ...]]] = [
        ("starts", ("init_position_noise", "init_heading_noise"))]
    groups += [(LABELS.get(k, k), (k,)) for k in conditions if not k.startswith("init_")]
    out = [("train split", "train", {}), ("test split", "test", {})]
    for label, keys in groups:
        out.append((f"test, train {label}", "test",
                    {k: _value_of(train, k, conditions[k]) for k in keys}))
    for label, keys in groups:
        out.append((f"train, test {label}", "train", {k: conditions[k] for k in keys}))
    if procedural:
        out += _procedural_geometry(train)
    return out


def case_row(run: str, scenario: str, label: str, split: str, overrides: Mapping[str, Any],
             episodes: int, seed: int, show: int = 0) -> str:
    """One table row: ``run`` on ``episodes`` episodes from ``seed`` of the case ``label``
    (``split`` and ``overrides``). A ``procedural`` case whose draws the rejection rules
    all refuse gets a row that says why (the :class:`TaskRejectedError`) instead of
    stopping the table; any other error stops it."""
    try:
        config = make_config(scenario, merge_overrides(overrides, {"split": split}))
        actor, info = load_actor(run, config)
        rollout = run_episodes(policy_config(config, info), actor, episodes, seed)
    except TaskRejectedError as error:
        return f"| {label} | not drawn: {error} | | | |"
    per_episode = rollout.metrics()
    tail = np.asarray(metric_values(per_episode, "tail_tracking_error"))
    contact = np.mean(metric_values(per_episode, "contact_share"))
    row = f"| {label} | {tail.mean():.3f} | {tail.max():.3f} | {contact:.2f} |"
    if "clearance" not in rollout.arrays:
        return row + " n/a |"
    per_robot = np.nanmin(rollout.arrays["clearance"], axis=1)  # (episodes, robots)
    smallest = per_robot.min(axis=1)
    row += f" {smallest.min():.3f} |"
    if show:
        row += (f" first {show}: {np.round(smallest[:show], 3).tolist()},"
                f" robots {per_robot.argmin(axis=1)[:show].tolist()} |")
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="policies: expert, random or SB3 run directories")
    parser.add_argument("--scenario", default="triangle_obstacle")
    parser.add_argument("--seed", type=int, default=1000, help="seed of episode 0")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--show", type=int, default=0, help="episodes listed per case")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="an override under every case (repeatable)")
    args = parser.parse_args()
    base = parse_overrides(args.set)
    seeds = list(range(args.seed, args.seed + args.episodes))
    for run in args.runs:
        shown = f" with {', '.join(args.set)}" if args.set else ""
        print(f"## {run} on {args.scenario}{shown}, seeds {seeds[0]}-{seeds[-1]}\n")
        print("| case | tail mean [m] | tail max [m] | contact share | smallest clearance [m] |")
        print("|---|---:|---:|---:|---:|")
        for label, split, overrides in cases(args.scenario, base):
            print(case_row(run, args.scenario, label, split, merge_overrides(base, overrides),
                           args.episodes, args.seed, args.show), flush=True)
        print()


if __name__ == "__main__":
    main()
