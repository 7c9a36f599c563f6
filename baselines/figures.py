"""Figures and videos of evaluations (matplotlib and pygame imported lazily).

* :func:`plot_episode` — one episode with :func:`formation_envs.figures.plot_trajectory`;
* :func:`save_episode_video` — one episode as a GIF/MP4 drawn by
  :class:`formation_envs.render.Renderer`;
* :func:`plot_metric_bars` — metrics of several policies or groups of runs, with their 95%
  intervals as error bars;
* :func:`plot_learning_curves` — episode return over training timesteps of run directories
  (groups of runs as their mean with a min-max band);
* :func:`plot_overlay` — trajectories of several policies on the same seed, overlaid.

Every file is written atomically (temporary file, then rename).
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from formation_envs.atomic import atomic_path
from formation_envs.figures import plot_trajectory
from formation_envs.metrics import LOWER_IS_BETTER
from formation_envs.render import Renderer, save_video

from .rollout import Rollout
from .stats import DERIVED_LOWER_IS_BETTER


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


def _short(label: str, width: int = 14) -> str:
    """A tick label wrapped onto lines of ``width`` characters (at most three)."""
    lines = textwrap.wrap(label, width, break_long_words=True, break_on_hyphens=False)
    return "\n".join(lines[:3]) + ("…" if len(lines) > 3 else "")


def plot_metric_bars(columns: Sequence[Any], metrics: Sequence[str],
                     path: str | os.PathLike[str]) -> str:
    """Bar chart per metric: each column's value with its 95% interval as error bar (PNG).

    Args:
        columns: Objects like :class:`baselines.tables.Column`: ``label``, ``kind``,
            ``point(metric) -> (value, low, high)`` (a policy's mean, a group's IQM,
            and the interval), ``run_means(metric)`` (drawn as dots for groups).
        metrics: One panel each; its title has the unit from
            :data:`formation_envs.metrics.METRICS_DOC`.
        path: Output file.

    The error bars are asymmetric, from the intervals themselves (never below the
    data: a percentile bootstrap interval lies inside the observed range).
    """
    from .tables import metric_unit, runs

    plt = _pyplot()
    cols = min(3, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    n = len(columns)
    width = max(4.2, 0.75 * n + 1.5)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, 3.4 * rows), squeeze=False,
                             constrained_layout=True)
    colors = plt.get_cmap("tab10")(np.arange(n) % 10)
    x = np.arange(n)
    ticks = [_short(c.label) + (f"\n({runs(len(c.results))})" if c.kind == "group" else "")
             for c in columns]
    for ax, name in zip(axes.flat, metrics, strict=False):
        values, below, above = [], [], []
        for c in columns:
            value, low, high = c.point(name)
            values.append(np.nan if value is None else value)
            below.append(0.0 if value is None or low is None else max(value - low, 0.0))
            above.append(0.0 if value is None or high is None else max(high - value, 0.0))
        ax.bar(x, values, yerr=[below, above], color=colors, capsize=4,
               error_kw={"elinewidth": 1.2})
        dots = "per-run means"
        for i, c in enumerate(columns):
            if c.kind == "group":
                pts = [v for v in c.run_means(name) if v is not None]
                ax.plot(np.full(len(pts), x[i]), pts, "o", ms=3.5, color="k", zorder=3,
                        label=dots)
                dots = None
        ax.set_xticks(x, ticks, rotation=30 if n > 3 else 0, ha="right" if n > 3 else "center",
                      fontsize=7.5)
        unit = metric_unit(name)
        arrow = " (lower is better)" if name in LOWER_IS_BETTER | DERIVED_LOWER_IS_BETTER else ""
        ax.set_title(f"{name} [{unit}]{arrow}" if unit else name + arrow, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        finite = np.abs([v for v in values if np.isfinite(v) and v != 0])
        if finite.size >= 2 and finite.max() / finite.min() > 100:  # spans decades
            ax.set_yscale("log" if all(v > 0 for v in values if np.isfinite(v)) else "symlog")
        if dots is None and ax is axes.flat[0]:
            ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    title = "mean over episodes with its 95% bootstrap interval"
    if dots is None:
        title += "; groups: IQM of the runs' episodes with its 95% bootstrap interval over runs"
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path)


def _band(curves: Sequence[Mapping[str, np.ndarray]],
          points: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """``(grid, mean, min, max)`` of the runs' ``ep_return_mean`` interpolated on a common
    timestep grid (where every run has data), or ``None`` without an overlap."""
    start = max(float(c["timesteps"][0]) for c in curves)
    stop = min(float(c["timesteps"][-1]) for c in curves)
    if stop < start:
        return None
    grid = np.linspace(start, stop, points) if stop > start else np.array([start])
    ys = np.stack([np.interp(grid, c["timesteps"], c["ep_return_mean"]) for c in curves])
    return grid, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def plot_learning_curves(curves: Mapping[str, Mapping[str, np.ndarray]],
                         path: str | os.PathLike[str],
                         reference: Mapping[str, float] | None = None,
                         groups: Mapping[str, Sequence[Mapping[str, np.ndarray]]] | None = None,
                         ) -> str:
    """Mean episode return (per robot) over training timesteps (PNG).

    Args:
        curves: Single runs, ``label -> {"timesteps": (K,), "ep_return_mean": (K,)}``
            (:func:`baselines.callbacks.read_curve`), one line each.
        path: Output file.
        reference: Optional ``label -> return`` drawn as horizontal lines (e.g.
            the expert's evaluation return).
        groups: ``label -> [curve, ...]``: several runs of one method, drawn as the
            mean over runs with a min-max band, each run interpolated on a common
            timestep grid (the span every run covers).
    """
    from .tables import runs

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2), constrained_layout=True)
    k = 0
    for label, curve in curves.items():
        ax.plot(curve["timesteps"], curve["ep_return_mean"], label=label, lw=1.5,
                color=f"C{k % 10}", marker="o" if curve["timesteps"].size < 4 else None, ms=3)
        k += 1
    for label, members in (groups or {}).items():
        color = f"C{k % 10}"
        k += 1
        band = _band(members) if len(members) > 1 else None
        if band is None:  # one run, or runs without a common span: each as a thin line
            for j, curve in enumerate(members):
                ax.plot(curve["timesteps"], curve["ep_return_mean"], lw=1.0, color=color,
                        marker="o" if curve["timesteps"].size < 4 else None, ms=3,
                        label=f"{label} ({runs(len(members))})" if j == 0 else None)
            continue
        grid, mean, low, high = band
        ax.plot(grid, mean, lw=1.8, color=color, marker="o" if grid.size == 1 else None,
                label=f"{label} (mean of {len(members)} runs)")
        ax.fill_between(grid, low, high, color=color, alpha=0.2, lw=0,
                        label=f"{label} (min-max over runs)")
    for i, (label, value) in enumerate((reference or {}).items()):
        ax.axhline(value, ls="--", lw=1, color=f"C{(k + i) % 10}", label=label)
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
    rollout0 = next(iter(rollouts.values()))
    first = rollout0.trajectory(k)
    cfg = first.config  # episode k's own task (the procedural scenario draws one per episode)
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
    ax.set_title(f"{cfg.name}, seed {int(rollout0.seeds[k])}")
    axr.set_xlabel("t [s]")
    axr.set_ylabel(r"mean tracking error $\rho$ [m]")
    axr.set_yscale("log")
    axr.grid(True, which="both", alpha=0.3)
    axr.legend(fontsize=8)
    return save_figure(fig, path)
