"""``python -m formation_envs``: run the expert on a scenario, print the paper's metrics
and write its figure.

    python -m formation_envs                              # triangle (Fig. 1) and Fig. 2
    python -m formation_envs --scenario line_sine --out figures-out

The figures go to ``--out`` (default ``docs/figures``, relative to the working
directory); the absolute path of every file written is printed.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

from . import scenarios
from .cli import HelpFormatter, nonnegative_int
from .figures import PAPER_FIGURES, write_figures
from .metrics import paper_metrics
from .rollout import simulate


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m formation_envs``."""
    parser = argparse.ArgumentParser(
        prog="python -m formation_envs",
        description="Run Algorithm III.1 (the expert) on scenarios, print the paper's metrics "
                    "and write each scenario's figure.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--scenario", action="append", choices=scenarios.names(),
                        metavar="NAME",
                        help="scenario to run, repeatable; one of "
                             f"{', '.join(scenarios.names())} (default: the paper's two "
                             f"figures, {' and '.join(PAPER_FIGURES)})")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="seed of the episode's start noise")
    parser.add_argument("--out", default=os.path.join("docs", "figures"),
                        help="folder for the PNGs, relative to the working directory; the "
                             "absolute paths written are printed")
    parser.add_argument("--no-figures", action="store_true", help="print the metrics only")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    names = args.scenario or list(PAPER_FIGURES)
    for name in names:
        traj = simulate(name, policy="expert", seed=args.seed)
        print(f"{name} (expert, seed {args.seed})")
        for key, value in paper_metrics(traj).items():
            text = "n/a" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
            print(f"  {key:28s} {text}")
    if not args.no_figures:
        for path in write_figures(args.out, names, seed=args.seed):
            print(f"wrote {os.path.abspath(path)}")


if __name__ == "__main__":
    main()
