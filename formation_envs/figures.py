"""Regenerate the paper's figures (and one per scenario) as PNGs.

Usage::

    python -m formation_envs.figures --out docs/figures            # Fig. 1 and Fig. 2
    python -m formation_envs.figures --out docs/figures --all      # every scenario

``--out`` is relative to the working directory (default ``docs/figures``); the
absolute path of every PNG written is printed.

Each PNG shows, on the left, the leader's path (grey band), the trajectories of
the robots (solid, one colour each), their virtual references (dotted, same
colour) and the leader (dashed); at four instants evenly spaced from the start to
the end (``snapshots``), the robots joined in index order (thin grey outline),
the leader (+) and each robot's heading (arrow); the obstacles (dark discs) with
the distance at which avoidance acts (dotted circles). On the right:
:math:`F(\\tilde x_d)` of the references and :math:`F(x - x_0)` of the robots over
time (log scale, floored at 1e-30), and each robot's tracking error
:math:`\\rho_i` beside :math:`c_0/\\gamma` (dotted) and, with obstacles, the
smallest obstacle clearance (dashed). Requires the ``render`` extra (matplotlib).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

import numpy as np

from . import scenarios
from .cli import HelpFormatter, nonnegative_int
from .rollout import Trajectory, simulate

#: Figure name per scenario for the paper's figures.
PAPER_FIGURES = {"triangle": "fig1_triangle", "triangle_obstacle": "fig2_triangle_obstacle"}


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "figures need matplotlib: pip install 'formation-envs[render]'"
        ) from exc
    return plt


def plot_trajectory(traj: Trajectory, title: str | None = None, snapshots: int = 4):
    """A matplotlib figure of one trajectory (see module docstring)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(12, 5.2), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.6, 1.0])
    ax = fig.add_subplot(grid[:, 0])
    colors = plt.get_cmap("tab10")(np.arange(traj.poses.shape[1]) % 10)
    path = traj.config.path.sample(400)
    ax.plot(path[:, 0], path[:, 1], color="0.8", lw=6, zorder=0, label="leader path")
    for x, y, r in traj.obstacles:
        ax.add_patch(plt.Circle((x, y), r, color="0.35", alpha=0.8, zorder=1))
        ax.add_patch(plt.Circle((x, y), r + traj.config.obstacle_activation, fill=False,
                                ls=":", color="0.5", zorder=1))
    ax.plot(traj.leader[:, 0], traj.leader[:, 1], "k--", lw=1.2, label="virtual leader")
    for i, c in enumerate(colors):
        ax.plot(traj.poses[:, i, 0], traj.poses[:, i, 1], color=c, lw=1.6,
                label="robots" if i == 0 else None)
        ax.plot(traj.refs[:, i, 0], traj.refs[:, i, 1], ":", color=c, lw=1.2,
                label="references" if i == 0 else None)
    for k in np.linspace(0, len(traj) - 1, snapshots).astype(int):
        pts = traj.poses[k, :, :2]
        ring = np.vstack([pts, pts[:1]]) if len(pts) > 2 else pts
        ax.plot(ring[:, 0], ring[:, 1], "-", color="0.3", lw=0.7, alpha=0.7)
        ax.plot(*traj.leader[k], "k+", ms=8)
        for i, c in enumerate(colors):
            x, y, phi = traj.poses[k, i]
            ax.arrow(x, y, 0.12 * np.cos(phi), 0.12 * np.sin(phi), head_width=0.05,
                     color=c, length_includes_head=True)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or traj.config.name)
    axf = fig.add_subplot(grid[0, 1])
    axf.semilogy(traj.t, np.maximum(traj.F_refs, 1e-30), label=r"$F(\tilde x_d)$ references")
    axf.semilogy(traj.t, np.maximum(traj.F_robots, 1e-30), label=r"$F(x - x_0)$ robots")
    axf.set_ylabel("formation error F")
    axf.legend(fontsize=8)
    axf.grid(True, which="both", alpha=0.3)
    axr = fig.add_subplot(grid[1, 1], sharex=axf)
    for i, c in enumerate(colors):
        axr.plot(traj.t, traj.rho[:, i], color=c, lw=1.2)
    g = traj.config.gains
    axr.axhline(g.c0 / g.gamma, color="k", ls=":", lw=1, label=r"$c_0/\gamma$")
    if traj.clearance is not None:
        axr.plot(traj.t, traj.clearance.min(axis=1), color="0.4", ls="--", lw=1,
                 label="min obstacle clearance")
    axr.set_xlabel("t [s]")
    axr.set_ylabel(r"tracking error $\rho_i$ [m]")
    axr.legend(fontsize=8)
    axr.grid(True, alpha=0.3)
    return fig


def write_figures(out: str, names: Sequence[str], seed: int = 0) -> list[str]:
    """Simulate the expert on each scenario and write ``<out>/<figure>.png``."""
    os.makedirs(out, exist_ok=True)
    plt = _pyplot()
    written = []
    for name in names:
        traj = simulate(name, policy="expert", seed=seed)
        fig = plot_trajectory(traj, title=f"{name} (expert, seed {seed})")
        path = os.path.join(out, PAPER_FIGURES.get(name, name) + ".png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m formation_envs.figures``."""
    parser = argparse.ArgumentParser(
        prog="python -m formation_envs.figures",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--out", default=os.path.join("docs", "figures"),
                        help="output folder, relative to the working directory; the absolute "
                             "paths written are printed")
    parser.add_argument("--all", action="store_true",
                        help="one figure per scenario (default: the paper's two figures)")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="seed of each episode's start noise")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    names = scenarios.names() if args.all else list(PAPER_FIGURES)
    for path in write_figures(args.out, names, seed=args.seed):
        print(os.path.abspath(path))


if __name__ == "__main__":
    main()
