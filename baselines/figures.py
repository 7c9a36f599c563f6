"""Figures and videos of evaluations (matplotlib and pygame imported lazily).

* :func:`plot_episode` — one episode with :func:`formation_envs.figures.plot_trajectory`;
* :func:`save_episode_video` — one episode as a GIF/MP4 drawn by
  :class:`formation_envs.render.Renderer`;
* :func:`plot_metric_bars` — metrics of several policies, mean with 95% CI error bars;
* :func:`plot_learning_curves` — episode return over training timesteps of run directories;
* :func:`plot_overlay` — trajectories of several policies on the same seed, overlaid.

Every file is written atomically (temporary file, then rename).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from formation_envs.atomic import atomic_path
from formation_envs.figures import plot_trajectory
from formation_envs.metrics import LOWER_IS_BETTER
from formation_envs.render import Renderer, save_video

from .rollout import Rollout


def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plots need matplotlib: pip install 'formation-envs[render]'") from exc
    return plt


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 110) -> str:
    """Save a matplotlib figure atomically and close it."""
    plt = _pyplot()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return os.fspath(path)


def plot_episode(rollout: Rollout, k: int, path: str | os.PathLike[str],
                 title: str | None = None) -> str:
    """Write episode ``k`` of ``rollout`` as the package's trajectory figure (PNG)."""
    fig = plot_trajectory(rollout.trajectory(k), title=title)
    return save_figure(fig, path)


def save_episode_video(rollout: Rollout, k: int, path: str | os.PathLike[str],
                       fps: int | None = None, size: int = 480) -> str:
    """Write episode ``k`` as a video (``.gif``, or ``.mp4`` with imageio-ffmpeg).

    Args:
        rollout: Recorded episodes.
        k: Episode index.
        path: Output file.
        fps: Frames per second (default: real time, ``1 / dt``, at most 50).
        size: Frame width [px].
    """
    cfg = rollout.config
    ep = rollout.episode(k)
    renderer = Renderer(cfg, "rgb_array", size=size)
    frames = []
    for j in range(ep["t"].shape[0]):
        renderer.record(ep["poses"][j, :, :2])
        frames.append(renderer.draw(ep["poses"][j], ep["refs"][j], ep["leader"][j],
                                    float(ep["t"][j]), float(ep["F_robots"][j])))
    renderer.close()
    fps = fps or int(min(50, max(1, round(1.0 / cfg.dt))))
    return save_video(frames, path, fps=fps)


def plot_metric_bars(
    results: Sequence[Mapping[str, Any]], labels: Sequence[str], metrics: Sequence[str],
    path: str | os.PathLike[str],
) -> str:
    """Bar chart per metric: each policy's mean with its 95% CI as error bar (PNG)."""
    plt = _pyplot()
    cols = min(3, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False,
                             constrained_layout=True)
    colors = plt.get_cmap("tab10")(np.arange(len(labels)) % 10)
    x = np.arange(len(labels))
    for ax, name in zip(axes.flat, metrics, strict=False):
        means, lo, hi = [], [], []
        for res in results:
            agg = res["aggregate"][name]
            mean = agg["mean"]
            means.append(np.nan if mean is None else mean)
            half = agg["ci95_halfwidth"]
            lo.append(0.0 if half is None else half)
            hi.append(0.0 if half is None else half)
        ax.bar(x, means, yerr=[lo, hi], color=colors, capsize=4)
        ax.set_xticks(x, labels, rotation=20, ha="right", fontsize=8)
        arrow = " (lower is better)" if name in LOWER_IS_BETTER else ""
        ax.set_title(name + arrow, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        finite = np.abs([v for v in means if np.isfinite(v) and v != 0])
        if finite.size >= 2 and finite.max() / finite.min() > 100:  # spans decades
            ax.set_yscale("log" if all(v > 0 for v in means) else "symlog")
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    return save_figure(fig, path)


def plot_learning_curves(curves: Mapping[str, Mapping[str, np.ndarray]],
                         path: str | os.PathLike[str],
                         reference: Mapping[str, float] | None = None) -> str:
    """Mean episode return (per robot) over training timesteps, one line per run (PNG).

    Args:
        curves: ``label -> {"timesteps": (K,), "ep_return_mean": (K,)}``.
        path: Output file.
        reference: Optional ``label -> return`` drawn as horizontal lines (e.g.
            the expert's evaluation return).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for label, curve in curves.items():
        ax.plot(curve["timesteps"], curve["ep_return_mean"], label=label, lw=1.5)
    for i, (label, value) in enumerate((reference or {}).items()):
        ax.axhline(value, ls="--", lw=1, color=f"C{(len(curves) + i) % 10}", label=label)
    ax.set_xlabel("timesteps (robot-steps)")
    ax.set_ylabel("episode return (mean of recent episodes)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_overlay(rollouts: Mapping[str, Rollout], path: str | os.PathLike[str],
                 k: int = 0) -> str:
    """Episode ``k`` of several policies (same scenario and seed) overlaid (PNG).

    Left: the robots' paths (one line style per policy, one colour per robot),
    the leader path and obstacles. Right: the mean tracking error over time.
    """
    plt = _pyplot()
    first = next(iter(rollouts.values()))
    cfg = first.config
    fig = plt.figure(figsize=(12, 5), constrained_layout=True)
    grid = fig.add_gridspec(1, 2, width_ratios=[1.6, 1.0])
    ax = fig.add_subplot(grid[0, 0])
    axr = fig.add_subplot(grid[0, 1])
    path_xy = cfg.path.sample(400)
    ax.plot(path_xy[:, 0], path_xy[:, 1], color="0.85", lw=6, zorder=0, label="leader path")
    for x, y, r in first.obstacles:
        ax.add_patch(plt.Circle((x, y), r, color="0.35", alpha=0.8, zorder=1))
    colors = plt.get_cmap("tab10")(np.arange(cfg.m) % 10)
    styles = ["-", "--", ":", "-."]
    for j, (label, ro) in enumerate(rollouts.items()):
        ep = ro.episode(k)
        ls = styles[j % len(styles)]
        for i, c in enumerate(colors):
            ax.plot(ep["poses"][:, i, 0], ep["poses"][:, i, 1], ls, color=c, lw=1.4,
                    label=label if i == 0 else None)
        end = ep["poses"][-1, :, :2]
        ring = np.vstack([end, end[:1]]) if len(end) > 2 else end
        ax.plot(ring[:, 0], ring[:, 1], ls, color="0.3", lw=0.8)
        axr.plot(ep["t"], ep["rho"].mean(axis=1), ls, color="k" if j == 0 else f"C{j}",
                 label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{cfg.name}, seed {int(first.seeds[k])}")
    axr.set_xlabel("t [s]")
    axr.set_ylabel(r"mean tracking error $\rho$ [m]")
    axr.set_yscale("log")
    axr.grid(True, which="both", alpha=0.3)
    axr.legend(fontsize=8)
    return save_figure(fig, path)
