"""Print the result tables of results/README.md from the committed comparisons.

``python results/summary.py`` reads ``results/<scenario>/compare_{train,test}/comparison.json``
(written by ``results/regenerate.sh compare``) and prints, per scenario, one Markdown table
of selected metrics on both splits, then the learning-results issue's bounds checked for
every trained run against the expert on the same episodes:

* train split: tail tracking error <= 1.2x the expert's, no obstacle collision, minimum
  obstacle clearance >= half the expert's, no episode with an obstacle or robot contact
  (``contact_share`` 0; a robot contact: centres at most a diameter apart, per episode, not
  the mean separation), control effort <= 3x the expert's;
* test split: tail tracking error <= 1.5x the expert's, a finish rate at least the
  expert's, no episode with an obstacle or robot contact (``contact_share`` 0).
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

SCENARIOS = ("triangle", "triangle_obstacle", "procedural")
#: (metric, header, format) of the tables in results/README.md.
COLUMNS = (
    ("tail_tracking_error", "tail ρ [m]", "{:.3f}"),
    ("mean_tracking_error", "mean ρ [m]", "{:.3f}"),
    ("obstacle_collisions", "collisions", "{:.1f}"),
    ("min_obstacle_clearance", "min clearance [m]", "{:.3f}"),
    ("control_effort", "effort", "{:.3f}"),
    ("finish_rate", "finished", "{:.2f}"),
    ("contact_share", "contact share", "{:.2f}"),
    ("return", "return", "{:.0f}"),
)


def load(root: str, scenario: str, split: str) -> dict[str, Any] | None:
    path = os.path.join(root, scenario, f"compare_{split}", "comparison.json")
    if not os.path.isfile(path):
        return None
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def cell(col: dict[str, Any], metric: str, fmt: str) -> str:
    m = col["metrics"].get(metric) or {}
    if col["kind"] == "group":
        if m.get("iqm") is None:
            return "n/a"
        if m.get("iqm_ci95_low") is None:  # a group of one run has no interval over runs
            return fmt.format(m["iqm"])
        return (f"{fmt.format(m['iqm'])} [{fmt.format(m['iqm_ci95_low'])}, "
                f"{fmt.format(m['iqm_ci95_high'])}]")
    if m.get("mean") is None:
        return "n/a"
    return fmt.format(m["mean"])


def table(docs: dict[str, dict[str, Any]]) -> str:
    head = "| policy | split | " + " | ".join(h for _, h, _ in COLUMNS) + " |"
    rows = [head, "|---|---|" + "---:|" * len(COLUMNS)]
    labels = [c["label"] for c in next(iter(docs.values()))["columns"]]
    for label in labels:
        for split, doc in docs.items():
            col = next(c for c in doc["columns"] if c["label"] == label)
            n = len(col["members"])
            name = label if col["kind"] == "policy" else \
                f"{label} ({n} seed{'s' if n > 1 else ''}, IQM)"
            rows.append(f"| {name} | {split} | " + " | ".join(
                cell(col, m, f) for m, _, f in COLUMNS) + " |")
    return "\n".join(rows)


def _run_values(col: dict[str, Any], metric: str) -> list[float | None]:
    m = col["metrics"].get(metric) or {}
    if col["kind"] == "group":
        return list(m.get("run_means") or [None] * len(col["members"]))
    return [m.get("mean")]


def bounds(docs: dict[str, dict[str, Any]]) -> str:
    rows = ["| run | tail ≤ 1.2× | 0 collisions | clearance ≥ ½× | no contact | effort ≤ 3× "
            "| test tail ≤ 1.5× | test finished ≥ expert | test: no contact |",
            "|---|" + "---|" * 8]
    train, test = docs.get("train"), docs.get("test")
    if train is None or test is None:
        return ""
    ref = {s: next(c for c in d["columns"] if c["label"] == d["reference"]) for s, d in docs.items()}

    def expert(split: str, metric: str) -> float | None:
        return (ref[split]["metrics"].get(metric) or {}).get("mean")

    for col in train["columns"]:
        if col["label"] in (train["reference"], "random"):
            continue
        tcol = next(c for c in test["columns"] if c["label"] == col["label"])
        members = col["members"] or [col["label"]]
        vals = {m: _run_values(col, m) for m, _, _ in COLUMNS}
        tvals = {m: _run_values(tcol, m) for m in ("tail_tracking_error", "finish_rate",
                                                   "contact_share")}
        for k, member in enumerate(members):
            def ok(cond: bool | None) -> str:
                return "n/a" if cond is None else ("yes" if cond else "**no**")

            def ratio(v: float | None, e: float | None, limit: float) -> str:
                if v is None or e is None:
                    return "n/a"
                return f"{v / e:.2f}× " + ok(v <= limit * e)

            clearance, e_clear = vals["min_obstacle_clearance"][k], expert("train",
                                                                            "min_obstacle_clearance")
            contact = vals["contact_share"][k]  # per episode: a mean separation hides one
            rows.append("| " + " | ".join([
                os.path.basename(str(member)),
                ratio(vals["tail_tracking_error"][k], expert("train", "tail_tracking_error"), 1.2),
                ok(vals["obstacle_collisions"][k] == 0),
                "n/a" if clearance is None or e_clear is None else
                f"{clearance:.3f} m " + ok(clearance >= 0.5 * e_clear),
                "n/a" if contact is None else f"{contact:.2f} " + ok(contact == 0.0),
                ratio(vals["control_effort"][k], expert("train", "control_effort"), 3.0),
                ratio(tvals["tail_tracking_error"][k], expert("test", "tail_tracking_error"), 1.5),
                "n/a" if tvals["finish_rate"][k] is None else
                f"{tvals['finish_rate'][k]:.2f} " + ok(
                    tvals["finish_rate"][k] >= (expert("test", "finish_rate") or 0.0)),
                "n/a" if tvals["contact_share"][k] is None else
                f"{tvals['contact_share'][k]:.2f} " + ok(tvals["contact_share"][k] == 0.0),
            ]) + " |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=os.path.dirname(os.path.abspath(__file__)),
                        help="the results folder")
    parser.add_argument("--scenario", action="append", metavar="NAME",
                        help=f"a scenario folder under the root (repeatable; default: "
                             f"{', '.join(SCENARIOS)})")
    args = parser.parse_args()
    for scenario in args.scenario or SCENARIOS:
        docs = {s: d for s in ("train", "test") if (d := load(args.root, scenario, s))}
        if not docs:
            continue
        first = next(iter(docs.values()))
        seeds = first["seeds"]
        print(f"### {scenario}\n\n{first['episodes']} episodes per policy and split "
              f"(seeds {seeds[0]}-{seeds[-1]}); groups: IQM over seeds and episodes "
              "[95% bootstrap over runs]; policies: mean.\n")
        print(table(docs) + "\n")
        b = bounds(docs)
        if b:
            print(b + "\n")


if __name__ == "__main__":
    main()
