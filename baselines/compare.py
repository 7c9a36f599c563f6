"""``python -m baselines.compare``: several policies side by side, as tables and plots.

Examples::

    # result files from baselines.evaluate
    python -m baselines.compare expert.json ppo.json --out-dir cmp
    # run directories of baselines.train: their evaluation, the expert's, learning curves
    python -m baselines.compare runs/ppo_triangle_s0 runs/bc_triangle_s0 --out-dir cmp
    # evaluate first, then compare (same scenario, seeds and overrides for all)
    python -m baselines.compare --run expert --run random --run runs/ppo_triangle_s0 \\
        --scenario triangle --episodes 20 --out-dir cmp

Writes into ``--out-dir``: ``comparison.md`` and ``comparison.csv`` (mean ± 95% CI
per metric, one column per policy), ``comparison.json``, ``metrics.png`` (bars
with CI error bars), ``learning_curves.png`` (for run directories with a
learning curve) and ``overlay.png`` (the policies' trajectories on one seed,
re-run through the rollout loop).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from formation_envs.atomic import write_json_atomic, write_text_atomic

from .cli import ArgumentParser, nonnegative_int, positive_int, run
from .overrides import from_json_safe, make_config, parse_overrides, resolve_scenario
from .results import load_result, write_result
from .tables import check_same_seeds, comparison_document, csv_table, markdown_table

#: Metrics drawn as bars by default (obstacle metrics added for scenarios with obstacles).
DEFAULT_BAR_METRICS = ("return", "mean_tracking_error", "tail_tracking_error",
                       "mean_robot_formation_error", "path_progress", "control_effort")
OBSTACLE_METRICS = ("obstacle_collisions", "min_obstacle_clearance")


@dataclass
class Entry:
    """One column of the comparison.

    Attributes:
        label: Column name.
        result: The evaluation result document.
        source: Where it came from (file path, or ``None`` when evaluated here).
        run_dir: The training run directory, if any (for its learning curve).
    """

    label: str
    result: dict[str, Any]
    source: str | None = None
    run_dir: str | None = None


def _unique(label: str, taken: set[str]) -> str:
    out, k = label, 2
    while out in taken:
        out, k = f"{label}#{k}", k + 1
    taken.add(out)
    return out


def entries_from_inputs(inputs: Sequence[str]) -> list[Entry]:
    """Entries for result files and run directories.

    A run directory contributes its ``evaluation/model.json`` (written by
    ``train``) and, once, its ``evaluation/expert.json`` as the reference.

    Raises:
        ValueError: missing files or a run directory without an evaluation.
    """
    out: list[Entry] = []
    expert_added = False
    for item in inputs:
        if os.path.isdir(item):
            model = os.path.join(item, "evaluation", "model.json")
            if not os.path.isfile(model):
                raise ValueError(f"input: run directory {item!r} has no evaluation/model.json "
                                 "(train it with eval.episodes > 0, or pass --run)")
            out.append(Entry("", load_result(model), model, os.path.abspath(item)))
            expert = os.path.join(item, "evaluation", "expert.json")
            if not expert_added and os.path.isfile(expert):
                out.append(Entry("", load_result(expert), expert))
                expert_added = True
        else:
            result = load_result(item)
            expert_added |= result["policy"]["kind"] == "expert"
            out.append(Entry("", result, item, result["policy"].get("run_dir")))
    return out


def _experts_first(entries: list[Entry]) -> list[Entry]:
    """Reference (first) column: the first expert result, if there is one; one expert only
    per scenario/seed set."""
    experts = [e for e in entries if e.result["policy"]["kind"] == "expert"]
    others = [e for e in entries if e.result["policy"]["kind"] != "expert"]
    return experts[:1] + others + experts[1:]


def _label_entries(entries: list[Entry], labels: Sequence[str] | None) -> None:
    if labels:
        if len(labels) != len(entries):
            raise ValueError(f"--labels: {len(labels)} labels for {len(entries)} results")
        for e, label in zip(entries, labels, strict=True):
            e.label = label
        return
    taken: set[str] = set()
    for e in entries:
        e.label = _unique(e.result["policy"].get("label") or e.result["policy"]["kind"], taken)


def _rerun_spec(result: dict[str, Any]) -> str:
    pol = result["policy"]
    return pol["model_path"] if pol["kind"] == "model" else pol["kind"]


def overlay_rollouts(entries: Sequence[Entry], seed: int) -> dict[str, Any]:
    """Re-run each entry's policy for one episode of ``seed`` (expert, models; random only
    when nothing else is there) through the rollout loop, in its result's scenario."""
    from .models import load_actor, policy_config
    from .rollout import run_episodes

    chosen = [e for e in entries if e.result["policy"]["kind"] != "random"]
    if len(chosen) < 2:
        chosen = list(entries)
    out = {}
    for e in chosen:
        res = e.result
        config = make_config(res["scenario"], {**from_json_safe(res["overrides"]),
                                               "split": res.get("split", "train")})
        actor, info = load_actor(_rerun_spec(res), config, algo=res["policy"].get("algo"),
                                 deterministic=res.get("deterministic", True))
        out[e.label] = run_episodes(policy_config(config, info), actor, 1, seed=seed)
    return out


def _safe_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", label).strip("_") or "policy"


def compare(entries: list[Entry], out_dir: str, labels: Sequence[str] | None = None,
            metrics: Sequence[str] | None = None, plots: bool = True,
            overlay_seed: int | None = None, log: Any = print) -> dict[str, Any]:
    """Write the tables, the comparison document and the plots of ``entries``.

    Returns:
        The comparison document (also written as ``comparison.json``).
    """
    if not entries:
        raise ValueError("input: nothing to compare (give result files, run directories or --run)")
    entries = _experts_first(entries)
    _label_entries(entries, labels)
    results = [e.result for e in entries]
    names = [e.label for e in entries]
    if not check_same_seeds(results):
        print("note: the results differ in scenario, overrides or seeds; the comparison is "
              "not on the same episodes", file=sys.stderr)
    os.makedirs(out_dir, exist_ok=True)
    doc = comparison_document(results, names, [e.source for e in entries])
    written = [os.path.join(out_dir, f) for f in ("comparison.md", "comparison.csv",
                                                  "comparison.json")]
    title = (f"# Comparison on {results[0]['scenario']}\n\n{results[0]['episodes']} episodes "
             f"per policy, seeds from {results[0]['seed']}; mean ± 95% CI (Student t). "
             f"Reference: {names[0]}.\n\n")
    write_text_atomic(written[0], title + markdown_table(results, names))
    write_text_atomic(written[1], csv_table(results, names))
    write_json_atomic(written[2], doc)
    if plots:
        from .callbacks import read_curve
        from .figures import plot_learning_curves, plot_metric_bars, plot_overlay

        if metrics is None:
            metrics = list(DEFAULT_BAR_METRICS)
            if any(r["scenario_info"]["n_obstacles"] for r in results):
                metrics += list(OBSTACLE_METRICS)
        path = os.path.join(out_dir, "metrics.png")
        written.append(plot_metric_bars(results, names, metrics, path))
        curves = {}
        for e in entries:
            curve_file = os.path.join(e.run_dir, "learning_curve.csv") if e.run_dir else None
            if curve_file and os.path.isfile(curve_file):
                curve = read_curve(curve_file)
                if curve["timesteps"].size:
                    curves[e.label] = curve
        if curves:
            reference = {f"{e.label} (evaluation)": e.result["aggregate"]["return"]["mean"]
                         for e in entries if e.result["policy"]["kind"] == "expert"}
            path = os.path.join(out_dir, "learning_curves.png")
            written.append(plot_learning_curves(curves, path, reference))
        if len(entries) >= 2:
            seed = results[0]["seed"] if overlay_seed is None else overlay_seed
            path = os.path.join(out_dir, "overlay.png")
            written.append(plot_overlay(overlay_rollouts(entries, seed), path))
    log(markdown_table(results, names).rstrip())
    for path in written:
        log(f"wrote {path}")
    return doc


def evaluate_runs(specs: Sequence[str], scenario: str, episodes: int, seed: int,
                  overrides: dict[str, Any], out_dir: str, algo: str | None = None) -> list[Entry]:
    """Evaluate each policy spec on the same episodes; results saved under ``out_dir/results``."""
    from .evaluate import evaluate

    out = []
    taken: set[str] = set()
    for spec in specs:
        _, result, info = evaluate(scenario, spec, episodes=episodes, seed=seed,
                                   overrides=overrides, algo=algo)
        name = _unique(_safe_name(info.label), taken)
        path = os.path.join(out_dir, "results", f"{name}.json")
        write_result(path, result)
        out.append(Entry("", result, path, info.run_dir))
    return out


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m baselines.compare",
        description="Compare policies: Markdown/CSV tables, metric bars, learning curves and "
                    "trajectory overlays.",
    )
    parser.add_argument("inputs", nargs="*", help="result JSON files or training run directories")
    parser.add_argument("--run", action="append", default=[], metavar="POLICY",
                        help="evaluate this policy first (expert, random, a model or run "
                             "directory); repeatable")
    parser.add_argument("--scenario", default="triangle", help="scenario for --run")
    parser.add_argument("--episodes", type=positive_int, default=10, help="episodes for --run")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="first seed for --run")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="config override for --run (repeatable)")
    parser.add_argument("--algo", help="algorithm of --run models without run.json")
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
    entries = entries_from_inputs(args.inputs)
    if args.run:
        scenario = resolve_scenario(args.scenario)
        entries += evaluate_runs(args.run, scenario, args.episodes, args.seed,
                                 parse_overrides(args.overrides), args.out_dir, args.algo)
    labels = [s.strip() for s in args.labels.split(",")] if args.labels else None
    compare(entries, args.out_dir, labels=labels, metrics=metrics, plots=not args.no_plots,
            overlay_seed=args.overlay_seed)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (2 with a one-line ``error:`` for bad input)."""
    return run(_main, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
