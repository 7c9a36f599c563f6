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
from .rollout import Trajectory, simulate


def paper_metrics(traj: Trajectory) -> dict[str, float | int | None]:
    """The numbers the paper's figures show, for one trajectory."""
    g = traj.config.gains
    half = len(traj) // 2
    out: dict[str, float | int | None] = {
        "steps": len(traj) - 1,
        "time_to_finish_s": None if traj.terminated_at is None else traj.terminated_at * traj.dt,
        "initial_F_refs": float(traj.F_refs[0]),
        "final_F_refs": float(traj.F_refs[-1]),
        "final_F_robots": float(traj.F_robots[-1]),
        "tail_max_rho_m": float(traj.rho[half:].max()),
        "rho_bound_c0_over_gamma_m": g.c0 / g.gamma,
        "safeguard_refinements": traj.refinements,
    }
    if traj.clearance is not None:
        out["min_obstacle_clearance_m"] = float(traj.clearance.min())
    if traj.separation is not None:
        out["min_robot_separation_m"] = float(traj.separation.min())
    return out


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
