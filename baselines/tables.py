"""Side-by-side tables of evaluation results (Markdown and CSV) and the comparison document.

A :class:`Column` is one column of a comparison: a single policy (one result document;
mean over episodes with a bootstrap interval) or a group of training runs of one method
(several result documents on the same episodes; IQM with a bootstrap interval over runs,
and the mean ± std of the per-run means). Statistics: :mod:`baselines.stats`. The
statistics are recomputed from each result's ``per_episode`` metrics, so every column
of a table uses the same interval method whatever wrote the file.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from formation_envs.metrics import LOWER_IS_BETTER, METRICS_DOC

from .stats import (
    AGGREGATED,
    DERIVED_LOWER_IS_BETTER,
    DERIVED_METRICS,
    GROUP_INTERVAL_METHOD,
    INTERVAL_METHOD,
    aggregate,
    aggregate_group,
)

#: Rows of the tables: every metric, the finish rate and the share of episodes with contact.
TABLE_METRICS: tuple[str, ...] = AGGREGATED
#: Definitions of the rows.
TABLE_DOC: dict[str, str] = {**METRICS_DOC, **DERIVED_METRICS}
#: What two results must share to be on the same episodes.
SETUP_KEYS: tuple[str, ...] = ("scenario", "split", "seeds", "overrides", "deterministic")


def fmt(value: float | None) -> str:
    """A number for a table: ``n/a`` for null, integers as such, 4 significant digits,
    scientific notation only outside [1e-3, 1e5) (``3.2e-18``, not ``0.0000``)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if value == 0:
        return "0"
    mag = abs(value)
    if float(value).is_integer() and mag < 1e6:
        return str(int(value))
    if 1e-3 <= mag < 1e5:
        text = f"{value:.4g}"
        return f"{value:.0f}" if "e" in text else text  # 12346, not 1.235e+04
    mantissa, exponent = f"{value:.3e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def runs(k: int) -> str:
    """``"1 run"``, ``"3 runs"``."""
    return f"{k} run" if k == 1 else f"{k} runs"


def metric_unit(name: str) -> str:
    """The unit of a table row from its definition (``"m"``, ``"s"``, ``"1"``, ``"count"``)."""
    units = re.findall(r"\[([^\]]+)\]", TABLE_DOC.get(name, ""))
    return units[-1] if units else ""


def setup_of(result: Mapping[str, Any]) -> dict[str, Any]:
    """What defines the episodes of a result (:data:`SETUP_KEYS`; a missing split is
    ``"train"``, a missing ``deterministic`` is ``True``)."""
    return {"scenario": result["scenario"], "split": result.get("split", "train"),
            "seeds": list(result["seeds"]), "overrides": result.get("overrides") or {},
            "deterministic": bool(result.get("deterministic", True))}


def setup_differences(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """The :data:`SETUP_KEYS` in which two setups (:func:`setup_of`) differ."""
    return [k for k in SETUP_KEYS if a[k] != b[k]]


def check_same_seeds(results: Sequence[Mapping[str, Any]]) -> bool:
    """Whether every result was evaluated on the same scenario, split, overrides, seeds
    and action mode (deterministic or not): the same episodes."""
    first = setup_of(results[0])
    return all(not setup_differences(setup_of(r), first) for r in results[1:])


def seed_range(seeds: Sequence[int]) -> str:
    """``"seeds 1000-1019"`` for consecutive seeds, else the list (shortened)."""
    seeds = list(seeds)
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    shown = ", ".join(map(str, seeds[:6]))
    return f"seeds {shown}{', ...' if len(seeds) > 6 else ''}"


def flat_overrides(overrides: Mapping[str, Any], prefix: str = "") -> list[str]:
    """``{"gains": {"gamma": 5}}`` as ``["gains.gamma=5"]``."""
    out = []
    for key, value in overrides.items():
        if isinstance(value, Mapping) and value:
            out += flat_overrides(value, f"{prefix}{key}.")
        else:
            out.append(f"{prefix}{key}={value}")
    return out


@dataclass
class Column:
    """One column of a comparison.

    Attributes:
        label: Column name.
        kind: ``"policy"`` (one result) or ``"group"`` (several training runs).
        results: The result documents (one per run; one for a policy).
        files: Where each result was read or written (``None``: not saved).
        stats: ``metric -> statistics``: :func:`baselines.stats.summarize` for a
            policy, :func:`baselines.stats.summarize_group` for a group.
    """

    label: str
    kind: str
    results: list[dict[str, Any]]
    files: list[str | None] = field(default_factory=list)
    stats: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def members(self) -> list[str]:
        """Each run's training directory (or model path, or policy kind)."""
        out = []
        for r in self.results:
            pol = r["policy"]
            out.append(pol.get("run_dir") or pol.get("model_path") or pol["kind"])
        return out

    @property
    def display(self) -> str:
        """The table header: the label, with ``(k runs)`` for a group."""
        return f"{self.label} ({runs(len(self.results))})" if self.kind == "group" else self.label

    def point(self, name: str) -> tuple[float | None, float | None, float | None]:
        """``(value, low, high)`` of a metric: the mean and its interval for a policy,
        the IQM and its interval for a group (``None`` where undefined)."""
        s = self.stats[name]
        if self.kind == "group":
            return s["iqm"], s["iqm_ci95_low"], s["iqm_ci95_high"]
        return s["mean"], s["ci95_low"], s["ci95_high"]

    def run_means(self, name: str) -> list[float | None]:
        """Per-run means of a metric (one value for a policy)."""
        s = self.stats[name]
        return list(s["run_means"]) if self.kind == "group" else [s["mean"]]

    def cell(self, name: str) -> str:
        """``mean [low, high]``; for a group ``IQM [low, high] (mean ± std over k runs)``."""
        value, low, high = self.point(name)
        if value is None:
            return "n/a"
        text = fmt(value) if low is None else f"{fmt(value)} [{fmt(low)}, {fmt(high)}]"
        if self.kind == "group":
            s = self.stats[name]
            spread = fmt(s["mean"]) if s["std"] is None else f"{fmt(s['mean'])} ± {fmt(s['std'])}"
            text += f" ({spread} over {runs(s['n_runs'])})"
        return text

    def to_json(self) -> dict[str, Any]:
        """The column for ``comparison.json``."""
        first = self.results[0]
        return {
            "label": self.label, "kind": self.kind, "members": self.members,
            "files": list(self.files), "policies": [r["policy"] for r in self.results],
            "scenario": first["scenario"], "split": first.get("split", "train"),
            "episodes": first["episodes"], "seeds": list(first["seeds"]),
            "overrides": first.get("overrides") or {},
            "deterministic": bool(first.get("deterministic", True)),
            "metrics": {name: dict(self.stats[name]) for name in TABLE_METRICS},
        }


def policy_column(result: Mapping[str, Any], label: str, file: str | None = None) -> Column:
    """A single-policy column (statistics recomputed from ``per_episode``)."""
    return Column(label, "policy", [dict(result)], [file], aggregate(result["per_episode"]))


def group_column(results: Sequence[Mapping[str, Any]], label: str,
                 files: Sequence[str | None] | None = None) -> Column:
    """A column of several training runs evaluated on the same episodes.

    Raises:
        ValueError: no results, or results not on the same episodes.
    """
    if not results:
        raise ValueError(f"--group {label}: no runs")
    first = setup_of(results[0])
    for r in results[1:]:
        diff = setup_differences(setup_of(r), first)
        if diff:
            raise ValueError(f"--group {label}: the runs were not evaluated on the same "
                             f"episodes ({', '.join(diff)} differ)")
    return Column(label, "group", [dict(r) for r in results],
                  list(files) if files is not None else [None] * len(results),
                  aggregate_group([r["per_episode"] for r in results]))


def _row_name(name: str) -> str:
    unit = metric_unit(name)
    arrow = " ↓" if name in LOWER_IS_BETTER | DERIVED_LOWER_IS_BETTER else ""
    return f"{name} [{unit}]{arrow}" if unit else name + arrow


def columns_markdown(columns: Sequence[Column]) -> str:
    """A Markdown table: one row per metric (unit, ``↓``: lower is better), one column
    per policy or group (:meth:`Column.cell`)."""
    rows = ["| metric | " + " | ".join(c.display for c in columns) + " |",
            "|---|" + "---:|" * len(columns)]
    for name in TABLE_METRICS:
        rows.append(f"| {_row_name(name)} | " + " | ".join(c.cell(name) for c in columns) + " |")
    return "\n".join(rows) + "\n"


def columns_csv(columns: Sequence[Column]) -> str:
    """A CSV table: one row per metric. A policy gives ``<label>_mean``, ``_std``,
    ``_ci95_low``, ``_ci95_high``, ``_n``; a group ``<label>_iqm``, ``_iqm_ci95_low``,
    ``_iqm_ci95_high``, ``_mean``, ``_std`` (across runs), ``_n_runs``, ``_n``."""
    keys = {"policy": ("mean", "std", "ci95_low", "ci95_high", "n"),
            "group": ("iqm", "iqm_ci95_low", "iqm_ci95_high", "mean", "std", "n_runs", "n")}
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    header = ["metric"]
    for c in columns:
        header += [f"{c.label}_{k}" for k in keys[c.kind]]
    writer.writerow(header)
    for name in TABLE_METRICS:
        row: list[Any] = [name]
        for c in columns:
            s = c.stats[name]
            row += ["" if s[k] is None else s[k] for k in keys[c.kind]]
        writer.writerow(row)
    return buf.getvalue()


def comparison_header(columns: Sequence[Column]) -> str:
    """Title and the line that says on which episodes and how the columns were measured."""
    first = columns[0].results[0]
    setup = setup_of(first)
    overrides = flat_overrides(setup["overrides"])
    parts = [f"scenario `{setup['scenario']}`", f"split `{setup['split']}`",
             f"{first['episodes']} episodes per policy ({seed_range(setup['seeds'])}, the same "
             "for every column)",
             "deterministic actions" if setup["deterministic"] else "stochastic actions"]
    if overrides:
        parts.append("overrides " + ", ".join(f"`{o}`" for o in overrides))
    lines = [f"# Comparison on {setup['scenario']} ({setup['split']} split)", "",
             "; ".join(parts) + ".", "",
             f"Policies: mean [{INTERVAL_METHOD}]."]
    groups = [c for c in columns if c.kind == "group"]
    if groups:
        lines.append(f"Groups of k runs: {GROUP_INTERVAL_METHOD}; in parentheses the mean ± "
                     "sample std of the per-run means.")
    lines.append(f"Reference: {columns[0].label}. ↓: lower is better.")
    for c in groups:
        lines += ["", f"{c.label}: {runs(len(c.results))}: " + ", ".join(c.members)]
    return "\n".join(lines) + "\n\n"


def columns_document(columns: Sequence[Column]) -> dict[str, Any]:
    """JSON-ready summary of a comparison (``schema_version`` 2, ``kind: comparison``).

    Holds the setup (scenario, split, seeds, overrides), each column
    (:meth:`Column.to_json`: label, kind, members, per-metric statistics with
    per-run means for groups), ``table`` (``metric -> label -> statistics``), and
    ``ratio_to_reference``: each column's mean over the reference's (the first
    column, usually the expert) where both are non-zero numbers.
    """
    labels = [c.label for c in columns]
    first = columns[0].results[0]
    table = {name: {c.label: dict(c.stats[name]) for c in columns} for name in TABLE_METRICS}
    ratios = {}
    for name in TABLE_METRICS:
        base = columns[0].stats[name]["mean"]
        ratios[name] = {c.label: (None if base in (None, 0) or c.stats[name]["mean"] is None
                                  else c.stats[name]["mean"] / base) for c in columns}
    results = [r for c in columns for r in c.results]
    return {
        "schema_version": 2,
        "kind": "comparison",
        "labels": labels,
        "reference": labels[0],
        "scenario": first["scenario"],
        "split": first.get("split", "train"),
        "overrides": first.get("overrides") or {},
        "episodes": first["episodes"],
        "seeds": list(first["seeds"]),
        "deterministic": bool(first.get("deterministic", True)),
        "same_seeds": check_same_seeds(results),
        "interval": {"policy": INTERVAL_METHOD, "group": GROUP_INTERVAL_METHOD},
        "files": [f for c in columns for f in c.files],
        "policies": [r["policy"] for r in results],
        "columns": [c.to_json() for c in columns],
        "metrics_doc": dict(TABLE_DOC),
        "table": table,
        "ratio_to_reference": ratios,
    }


def _policy_columns(results: Sequence[Mapping[str, Any]], labels: Sequence[str],
                    files: Sequence[str | None] | None = None) -> list[Column]:
    files = list(files) if files is not None else [None] * len(results)
    return [policy_column(r, label, f) for r, label, f in zip(results, labels, files, strict=True)]


def markdown_table(results: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    """:func:`columns_markdown` of single-policy results."""
    return columns_markdown(_policy_columns(results, labels))


def csv_table(results: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> str:
    """:func:`columns_csv` of single-policy results."""
    return columns_csv(_policy_columns(results, labels))


def comparison_document(results: Sequence[Mapping[str, Any]], labels: Sequence[str],
                        files: Sequence[str | None] | None = None) -> dict[str, Any]:
    """:func:`columns_document` of single-policy results."""
    return columns_document(_policy_columns(results, labels, files))
