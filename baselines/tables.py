"""Side-by-side tables of evaluation results (Markdown and CSV) and the comparison document."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from typing import Any

from formation_envs.metrics import METRICS, METRICS_DOC

#: Rows of the tables: every metric and the finish rate.
TABLE_METRICS: tuple[str, ...] = (*METRICS, "finish_rate")


def _fmt(value: float | None) -> str:
    if value is None:
        return "n/a"
    return f"{value:.4g}"


def cell(agg: Mapping[str, Any]) -> str:
    """``mean ± CI half-width`` of one aggregated metric (``n/a`` when undefined)."""
    if agg["mean"] is None:
        return "n/a"
    if agg.get("ci95_halfwidth") is None:
        return _fmt(agg["mean"])
    return f"{_fmt(agg['mean'])} ± {_fmt(agg['ci95_halfwidth'])}"


def check_same_seeds(results: Sequence[Mapping[str, Any]]) -> bool:
    """Whether every result was evaluated on the same scenario, overrides and seeds."""
    first = results[0]
    return all(r["scenario"] == first["scenario"] and r["seeds"] == first["seeds"]
               and r["overrides"] == first["overrides"] for r in results[1:])


def markdown_table(results: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    """A Markdown table: one row per metric, one column per result (mean ± 95% CI)."""
    head = "| metric | " + " | ".join(labels) + " |"
    rule = "|---|" + "---:|" * len(labels)
    rows = [head, rule]
    for name in TABLE_METRICS:
        rows.append(f"| {name} | " + " | ".join(cell(r["aggregate"][name]) for r in results)
                    + " |")
    return "\n".join(rows) + "\n"


def csv_table(results: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    """A CSV table: one row per metric, ``<label>_mean``, ``_ci95_low``, ``_ci95_high``, ``_n``."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    header = ["metric"]
    for label in labels:
        header += [f"{label}_mean", f"{label}_std", f"{label}_ci95_low", f"{label}_ci95_high",
                   f"{label}_n"]
    writer.writerow(header)
    for name in TABLE_METRICS:
        row: list[Any] = [name]
        for r in results:
            a = r["aggregate"][name]
            row += ["" if a[k] is None else a[k]
                    for k in ("mean", "std", "ci95_low", "ci95_high", "n")]
        writer.writerow(row)
    return buf.getvalue()


def comparison_document(results: Sequence[Mapping[str, Any]], labels: Sequence[str],
                        files: Sequence[str | None] | None = None) -> dict[str, Any]:
    """JSON-ready summary of several results (``schema_version`` 1, ``kind: comparison``).

    Holds, per metric and label, the aggregate (mean, std, CI, n); the ratio of
    each mean to the first result's (the reference, usually the expert) where
    both are non-zero numbers; the scenario, seeds and whether they agree.
    """
    ref = results[0]["aggregate"]
    table: dict[str, dict[str, Any]] = {}
    ratios: dict[str, dict[str, float | None]] = {}
    for name in TABLE_METRICS:
        table[name] = {label: dict(r["aggregate"][name]) for label, r in zip(labels, results,
                                                                            strict=True)}
        base = ref[name]["mean"]
        ratios[name] = {
            label: (None if base in (None, 0) or r["aggregate"][name]["mean"] is None
                    else r["aggregate"][name]["mean"] / base)
            for label, r in zip(labels, results, strict=True)
        }
    return {
        "schema_version": 1,
        "kind": "comparison",
        "labels": list(labels),
        "reference": labels[0],
        "files": list(files) if files is not None else None,
        "policies": [r["policy"] for r in results],
        "scenario": results[0]["scenario"],
        "overrides": results[0]["overrides"],
        "seeds": results[0]["seeds"],
        "same_seeds": check_same_seeds(results),
        "metrics_doc": {**METRICS_DOC, "finish_rate": "fraction of episodes that finished [1]"},
        "table": table,
        "ratio_to_reference": ratios,
    }
