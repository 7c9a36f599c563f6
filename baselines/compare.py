"""``python -m baselines.compare``: policies and groups of training runs side by side, on the
same episodes, as tables and plots.

Examples::

    # policies and run directories, each evaluated here on the same 20 episodes
    python -m baselines.compare --run expert --run random --run runs/ppo_triangle_s0 \\
        --scenario triangle --episodes 20 --seed 1000 --out-dir cmp
    # run directories as positional inputs: re-evaluated like --run DIR (the expert is added)
    python -m baselines.compare runs/ppo_triangle_s0 runs/bc_triangle_s0 --out-dir cmp
    # several training seeds per method: one column per method (IQM over the runs' episodes)
    python -m baselines.compare --group ppo='results/triangle/ppo_s*' \\
        --group residual='results/triangle/residual_s*' --run random --scenario triangle \\
        --split test --episodes 20 --seed 1000 --out-dir results/triangle/compare_test
    # result files of baselines.evaluate, if they were evaluated on these very episodes
    python -m baselines.evaluate --policy expert --seed 1000 --episodes 20 --out expert.json
    python -m baselines.compare expert.json --run runs/ppo_triangle_s0 --out-dir cmp

Every column is measured on the same episodes: scenario ``--scenario``, split
``--split``, overrides ``--set``, seeds ``--seed`` ... ``--seed + --episodes - 1``,
deterministic actions. Policies (``--run``, run directories and model files given as
inputs, the members of each ``--group``) are evaluated here through
:func:`baselines.evaluate.evaluate` (each once per invocation; the results are saved
under ``OUT/results/``); a run directory's own ``evaluation/*.json`` is not used. A
result file given as input is accepted only if it was evaluated on the same episodes,
else the command stops and says what differs. The expert is the reference (first)
column, evaluated here unless it was given.

Statistics (:mod:`baselines.stats`): a single policy shows the mean over episodes with a
95% percentile bootstrap interval; a group (``--group LABEL=DIR[,DIR...]``, shell
patterns allowed) shows the interquartile mean of its runs' pooled episodes with a 95%
bootstrap interval over runs, and the mean ± std of the per-run means.

Writes into ``--out-dir``: ``comparison.md`` and ``comparison.csv`` (one row per metric,
one column per policy or group), ``comparison.json`` (everything, per-run means
included), ``metrics.png`` (bars with the intervals as error bars, per-run means as
dots), ``learning_curves.png`` (runs with a learning curve; groups as their mean with a
min-max band) and ``overlay.png`` (the policies' trajectories on one seed; a group's
first run).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formation_envs.atomic import write_json_atomic, write_text_atomic

from .cli import ArgumentParser, nonnegative_int, positive_int, run
from .overrides import json_safe, parse_overrides, resolve_scenario
from .policies import is_named
from .results import load_result, write_result
from .runs import CURVE_FILE, read_curve
from .tables import (
    Column,
    columns_csv,
    columns_document,
    columns_markdown,
    comparison_header,
    flat_overrides,
    group_column,
    policy_column,
    seed_range,
    setup_differences,
    setup_of,
)

#: Metrics drawn as bars by default (obstacle metrics added for scenarios with obstacles).
DEFAULT_BAR_METRICS = ("return", "mean_tracking_error", "tail_tracking_error",
                       "mean_robot_formation_error", "path_progress", "control_effort")
OBSTACLE_METRICS = ("obstacle_collisions", "min_obstacle_clearance")


@dataclass(frozen=True)
class Setup:
    """The episodes every column is measured on.

    Attributes:
        scenario: Scenario name.
        split: ``"train"`` or ``"test"``.
        episodes: Episodes per policy.
        seed: Seed of the first episode (episode ``k``: ``seed + k``).
        overrides: Config overrides (nested dict).
        algo: Algorithm of models without ``run.json``.
    """

    scenario: str
    split: str = "train"
    episodes: int = 20
    seed: int = 1000
    overrides: dict[str, Any] = field(default_factory=dict)
    algo: str | None = None

    @property
    def seeds(self) -> list[int]:
        return list(range(self.seed, self.seed + self.episodes))

    def as_result_setup(self) -> dict[str, Any]:
        """The setup as :func:`baselines.tables.setup_of` gives it for a result."""
        return {"scenario": self.scenario, "split": self.split, "seeds": self.seeds,
                "overrides": json_safe(self.overrides), "deterministic": True}


def describe(setup: dict[str, Any]) -> str:
    """``scenario triangle, split train, seeds 0-9, overrides max_cycles=20``."""
    text = f"scenario {setup['scenario']}, split {setup['split']}, {seed_range(setup['seeds'])}"
    overrides = flat_overrides(setup["overrides"])
    text += f", overrides {' '.join(overrides)}" if overrides else ", no overrides"
    return text + ("" if setup["deterministic"] else ", stochastic actions")


def _unique(label: str, taken: set[str]) -> str:
    out, k = label, 2
    while out in taken:
        out, k = f"{label}#{k}", k + 1
    taken.add(out)
    return out


def _safe_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") or "policy"


def _spec_key(spec: str) -> str:
    return spec if is_named(spec) else os.path.realpath(spec)


class Evaluator:
    """Evaluates policy specs on one :class:`Setup` through
    :func:`baselines.evaluate.evaluate`, each spec once (a cache keyed by the spec and
    the setup), and writes each result to ``out_dir/results/<label>.json``."""

    def __init__(self, setup: Setup, out_dir: str, log: Any = print) -> None:
        self.setup, self.out_dir, self.log = setup, out_dir, log
        self._cache: dict[tuple, tuple[dict[str, Any], str]] = {}
        self._names: set[str] = set()

    def __call__(self, spec: str) -> tuple[dict[str, Any], str]:
        """``(result, file)`` of ``spec`` on the setup's episodes."""
        from .evaluate import evaluate

        s = self.setup
        key = (_spec_key(spec), s.scenario, s.split, tuple(s.seeds),
               json.dumps(json_safe(s.overrides), sort_keys=True), s.algo)
        if key not in self._cache:
            _, result, info = evaluate(s.scenario, spec, episodes=s.episodes, seed=s.seed,
                                       overrides=s.overrides, algo=s.algo, split=s.split)
            name = _unique(_safe_name(info.label), self._names)
            path = os.path.join(self.out_dir, "results", f"{name}.json")
            write_result(path, result)
            self._cache[key] = (result, path)
        return self._cache[key]


def expand_members(label: str, items: Sequence[str]) -> list[str]:
    """The run directories of ``--group LABEL=...``: each item, or the sorted matches of
    a shell pattern (``*``, ``?``, ``[...]``).

    Raises:
        ValueError: a pattern that matches nothing, or a run listed twice.
    """
    out: list[str] = []
    for item in items:
        if glob.has_magic(item):
            matches = sorted(glob.glob(item))
            if not matches:
                raise ValueError(f"--group {label}: pattern {item!r} matches nothing")
            out += matches
        else:
            out.append(item)
    seen: set[str] = set()
    for member in out:
        key = os.path.realpath(member)
        if key in seen:
            raise ValueError(f"--group {label}: run {member!r} is listed twice")
        seen.add(key)
    return out


def parse_group(text: str) -> tuple[str, list[str]]:
    """``"ppo=runs/a,runs/b"`` -> ``("ppo", ["runs/a", "runs/b"])``.

    Raises:
        ValueError: no ``=``, an empty label or no directories.
    """
    label, sep, rest = text.partition("=")
    label = label.strip()
    items = [s.strip() for s in rest.split(",") if s.strip()]
    if not sep or not label or not items:
        raise ValueError(f"--group: expected LABEL=DIR[,DIR...], got {text!r}")
    return label, items


def _is_result_file(item: str) -> bool:
    return not (os.path.isdir(item) or item.endswith(".zip"))


def checked_result(path: str, setup: Setup) -> dict[str, Any]:
    """A result file given as input, if it was evaluated on the setup's episodes.

    Raises:
        ValueError: unreadable, or evaluated on other episodes (the message names the
            fields that differ).
    """
    result = load_result(path)
    want = setup.as_result_setup()
    have = setup_of(result)
    diff = setup_differences(have, want)
    if diff:
        raise ValueError(
            f"input: {path} was evaluated on {describe(have)}, the comparison is on "
            f"{describe(want)} ({', '.join(diff)} differ); pass the run directory instead "
            "(it is re-evaluated on the comparison's episodes) or matching "
            "--scenario/--split/--seed/--episodes/--set")
    return result


def build_columns(setup: Setup, out_dir: str, inputs: Sequence[str] = (),
                  specs: Sequence[tuple[str, str]] = (),
                  labels: Sequence[str] | None = None, log: Any = print) -> list[Column]:
    """The comparison's columns, all on ``setup``'s episodes, the reference first.

    Args:
        setup: The episodes.
        out_dir: Output folder (evaluations are saved under ``results/``).
        inputs: Result files (checked against ``setup``), run directories and model
            files (evaluated).
        specs: ``("run", SPEC)`` and ``("group", "LABEL=DIR[,DIR...]")`` in order.
        labels: Column names, reference first (default: the policies' labels and
            the groups' own).
        log: Where to report progress.

    Raises:
        ValueError: bad input, or a result file of other episodes.
    """
    evaluator = Evaluator(setup, out_dir, log)
    columns: list[Column] = []
    taken: set[str] = set()

    def single(result: dict[str, Any], file: str | None) -> None:
        label = _unique(result["policy"].get("label") or result["policy"]["kind"], taken)
        columns.append(policy_column(result, label, file))

    # result files are read (and refused), the labels counted, before anything runs
    given = {item: checked_result(item, setup) for item in inputs if _is_result_file(item)}
    expert_given = (any(r["policy"]["kind"] == "expert" for r in given.values())
                    or ("run", "expert") in specs)
    n_columns = len(inputs) + len(specs) + (not expert_given)
    if labels and len(labels) != n_columns:
        added = "" if expert_given else ", the expert added as the reference"
        raise ValueError(f"--labels: {len(labels)} labels for {n_columns} columns (reference "
                         f"first{added})")
    if labels and len(set(labels)) != len(labels):
        raise ValueError("--labels: the labels must be distinct")
    for item in inputs:
        if item in given:
            single(given[item], item)
        else:
            single(*evaluator(item))
    for kind, value in specs:
        if kind == "run":
            single(*evaluator(value))
            continue
        label, items = parse_group(value)
        members = expand_members(label, items)
        evaluated = [evaluator(m) for m in members]
        columns.append(group_column([r for r, _ in evaluated], _unique(label, taken),
                                    [f for _, f in evaluated]))
    if not columns:
        raise ValueError("input: nothing to compare (give run directories, result files, "
                         "--run or --group)")
    experts = [c for c in columns if c.kind == "policy"
               and c.results[0]["policy"]["kind"] == "expert"]
    if experts:
        columns.remove(experts[0])
        columns.insert(0, experts[0])
    else:
        result, file = evaluator("expert")
        columns.insert(0, policy_column(result, _unique("expert", taken), file))
    if labels:
        for c, label in zip(columns, labels, strict=True):
            c.label = label
    return columns


def overlay_rollouts(columns: Sequence[Column], seed: int) -> dict[str, Any]:
    """One episode (``seed``) of each column's policy (a group's first run; random only
    when fewer than two others), evaluated through :func:`baselines.evaluate.evaluate`
    on the columns' scenario, split and overrides."""
    from .evaluate import evaluate
    from .overrides import from_json_safe

    chosen = [c for c in columns if c.results[0]["policy"]["kind"] != "random"]
    if len(chosen) < 2:
        chosen = list(columns)
    out = {}
    for c in chosen:
        res = c.results[0]
        pol = res["policy"]
        spec = pol["model_path"] if pol["kind"] == "model" else pol["kind"]
        rollout, _, _ = evaluate(res["scenario"], spec, episodes=1, seed=seed,
                                 overrides=from_json_safe(res["overrides"]), algo=pol.get("algo"),
                                 deterministic=res.get("deterministic", True),
                                 split=res.get("split", "train"))
        out[c.label] = rollout
    return out


def learning_curves(columns: Sequence[Column]) -> tuple[dict[str, Any], dict[str, list]]:
    """``(single runs: label -> curve, groups: label -> [curves])`` of the columns whose
    runs have a non-empty ``learning_curve.csv``."""
    def curve_of(result: dict[str, Any]) -> dict[str, np.ndarray] | None:
        run_dir = result["policy"].get("run_dir")
        path = os.path.join(run_dir, CURVE_FILE) if run_dir else None
        if not path or not os.path.isfile(path):
            return None
        curve = read_curve(path)
        return curve if curve["timesteps"].size else None

    singles: dict[str, Any] = {}
    groups: dict[str, list] = {}
    for c in columns:
        curves = [cv for cv in (curve_of(r) for r in c.results) if cv is not None]
        if curves and c.kind == "group":
            groups[c.label] = curves
        elif curves:
            singles[c.label] = curves[0]
    return singles, groups


def compare(columns: list[Column], out_dir: str, metrics: Sequence[str] | None = None,
            plots: bool = True, overlay_seed: int | None = None,
            log: Any = print) -> dict[str, Any]:
    """Write the tables, the comparison document and the plots of ``columns``.

    Returns:
        The comparison document (also written as ``comparison.json``).
    """
    if not columns:
        raise ValueError("input: nothing to compare (give run directories, result files, "
                         "--run or --group)")
    os.makedirs(out_dir, exist_ok=True)
    doc = columns_document(columns)
    if not doc["same_seeds"]:
        print("note: the columns differ in scenario, split, overrides or seeds; the "
              "comparison is not on the same episodes", file=sys.stderr)
    written = [os.path.join(out_dir, f) for f in ("comparison.md", "comparison.csv",
                                                  "comparison.json")]
    table = columns_markdown(columns)
    write_text_atomic(written[0], comparison_header(columns) + table)
    write_text_atomic(written[1], columns_csv(columns))
    write_json_atomic(written[2], doc)
    if plots:
        from .figures import plot_learning_curves, plot_metric_bars, plot_overlay

        if metrics is None:
            metrics = list(DEFAULT_BAR_METRICS)
            if any(r["scenario_info"]["n_obstacles"] for c in columns for r in c.results):
                metrics += list(OBSTACLE_METRICS)
        path = os.path.join(out_dir, "metrics.png")
        written.append(plot_metric_bars(columns, metrics, path))
        singles, groups = learning_curves(columns)
        if singles or groups:
            reference = {f"{c.label} (evaluation)": c.stats["return"]["mean"]
                         for c in columns[:1]
                         if c.results[0]["policy"]["kind"] == "expert"}
            path = os.path.join(out_dir, "learning_curves.png")
            written.append(plot_learning_curves(singles, path, reference, groups=groups))
        if len(columns) >= 2:
            seed = columns[0].results[0]["seed"] if overlay_seed is None else overlay_seed
            path = os.path.join(out_dir, "overlay.png")
            written.append(plot_overlay(overlay_rollouts(columns, seed), path))
    log(table.rstrip())
    for path in written:
        log(f"wrote {path}")
    return doc


class _Append(argparse.Action):
    """Append ``(kind, value)`` to one list, so ``--run`` and ``--group`` keep their order."""

    def __call__(self, parser: Any, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        items = list(getattr(namespace, self.dest) or [])
        items.append((self.const, values))
        setattr(namespace, self.dest, items)


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m baselines.compare",
        description="Compare policies and groups of training runs on the same episodes: "
                    "Markdown/CSV/JSON tables, metric bars, learning curves and trajectory "
                    "overlays.",
    )
    parser.add_argument("inputs", nargs="*",
                        help="run directories or model files (evaluated as --run) and result "
                             "JSON files (only if evaluated on the same episodes)")
    parser.add_argument("--run", dest="columns", action=_Append, const="run", default=[],
                        metavar="POLICY",
                        help="one column: expert | random | zero | a model .zip | a run "
                             "directory; repeatable")
    parser.add_argument("--group", dest="columns", action=_Append, const="group", default=[],
                        metavar="LABEL=DIR[,DIR...]",
                        help="one column over several training runs (e.g. seeds); DIR may be "
                             "a shell pattern (quote it); repeatable")
    parser.add_argument("--scenario", default="triangle", help="scenario name or Gymnasium ID")
    parser.add_argument("--split", choices=["train", "test"], default="train",
                        help="scenario split: nominal (train) or held-out test conditions")
    parser.add_argument("--episodes", type=positive_int, default=20,
                        help="episodes per policy")
    parser.add_argument("--seed", type=nonnegative_int, default=1000,
                        help="seed of episode 0; episode k is seeded seed + k")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="config override (repeatable)")
    parser.add_argument("--algo", help="algorithm of models without run.json")
    parser.add_argument("--labels", help="comma-separated column names (reference first)")
    parser.add_argument("--metrics", help="comma-separated metrics for the bar plot")
    parser.add_argument("--overlay-seed", type=nonnegative_int,
                        help="episode seed of the trajectory overlay (default: the first seed)")
    parser.add_argument("--out-dir", default="comparison", help="output folder")
    parser.add_argument("--no-plots", action="store_true", help="tables only")
    return parser


def _main(args: argparse.Namespace) -> int:
    from formation_envs.metrics import METRICS

    metrics = None
    if args.metrics:
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        unknown = [m for m in metrics if m not in METRICS]
        if unknown:
            raise ValueError(f"--metrics: unknown metric {unknown[0]!r}; "
                             f"available: {', '.join(METRICS)}")
    if not args.inputs and not args.columns:
        raise ValueError("input: nothing to compare (give run directories, result files, "
                         "--run or --group)")
    setup = Setup(resolve_scenario(args.scenario), args.split, args.episodes, args.seed,
                  parse_overrides(args.overrides), args.algo)
    labels = [s.strip() for s in args.labels.split(",")] if args.labels else None
    columns = build_columns(setup, args.out_dir, args.inputs, args.columns, labels)
    compare(columns, args.out_dir, metrics=metrics, plots=not args.no_plots,
            overlay_seed=args.overlay_seed)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (2 with a one-line ``error:`` for bad input)."""
    return run(_main, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
