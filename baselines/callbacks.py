"""SB3 callbacks of ``baselines.train``: periodic atomic checkpoints and a learning-curve CSV."""

from __future__ import annotations

import csv
import os
import time
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .checkpoints import save_checkpoint

#: Columns of ``learning_curve.csv``.
CURVE_COLUMNS = ("timesteps", "episodes", "ep_return_mean", "ep_return_std", "ep_length_mean",
                 "wall_time_s")


class AtomicCheckpointCallback(BaseCallback):
    """Save an atomic checkpoint every ``every`` timesteps (see :mod:`baselines.checkpoints`).

    Named apart from SB3's ``CheckpointCallback``: this one writes the atomic
    checkpoints :func:`baselines.checkpoints.save_checkpoint` writes (model,
    ``VecNormalize`` statistics, optionally the replay buffer), which ``train
    --resume`` reads, and keeps the last ``keep``.

    Args:
        folder: Checkpoint folder.
        every: Interval [timesteps].
        keep: Checkpoints kept.
        vecnormalize: The training env's ``VecNormalize`` (or ``None``).
        replay_buffer: Also save an off-policy model's replay buffer.
    """

    def __init__(self, folder: str, every: int, keep: int, vecnormalize: Any = None,
                 replay_buffer: bool = False) -> None:
        super().__init__()
        self.folder, self.every, self.keep = folder, every, keep
        self.vecnormalize = vecnormalize
        self.replay_buffer = replay_buffer
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self._next:
            self.save()
            self._next = (self.model.num_timesteps // self.every + 1) * self.every
        return True

    def save(self) -> None:
        """Save a checkpoint now."""
        save_checkpoint(self.model, self.vecnormalize, self.folder, self.keep, self.replay_buffer)


class TimeLimitCallback(BaseCallback):
    """Stop training once ``seconds`` of wall time have passed since ``learn`` started.

    SB3 ends ``learn`` cleanly when a callback returns ``False``; the run is then
    saved and compared as if its timestep budget were spent.
    """

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = float(seconds)
        self.reached = False
        self._t0 = 0.0

    def _on_training_start(self) -> None:
        self._t0 = time.time()

    def _on_step(self) -> bool:
        self.reached = time.time() - self._t0 >= self.seconds
        return not self.reached


def truncate_curve(path: str, timesteps: int) -> None:
    """Drop learning-curve rows after ``timesteps`` (when resuming from an older checkpoint)."""
    if not os.path.isfile(path):
        return
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    kept = [r for r in rows if int(float(r["timesteps"])) <= timesteps]
    if len(kept) == len(rows):
        return
    from formation_envs.atomic import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=CURVE_COLUMNS)
        writer.writeheader()
        writer.writerows(kept)


def read_curve(path: str) -> dict[str, np.ndarray]:
    """``column -> array`` of a learning-curve CSV (empty arrays if it has no rows).

    Raises:
        ValueError: missing or malformed file.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ValueError(f"learning curve: cannot read {path!r} ({exc})") from exc
    try:
        return {c: np.array([float(r[c]) for r in rows]) for c in CURVE_COLUMNS}
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"learning curve: {path!r} is malformed ({exc})") from exc


class LearningCurveCallback(BaseCallback):
    """Append a row to ``learning_curve.csv`` every ``every`` timesteps.

    Each row has the mean and std of the returns of the robot-episodes that
    ended since the previous row (VecMonitor's per-row episode returns, i.e.
    each robot's own reward summed; their mean over robots equals the
    Gymnasium view's return), the number of episodes so far and the wall time.
    The file is appended to, so a resumed run continues its curve.

    Args:
        path: The CSV file.
        every: Interval [timesteps].
    """

    def __init__(self, path: str, every: int) -> None:
        super().__init__()
        self.path, self.every = path, every
        self._returns: list[float] = []
        self._lengths: list[float] = []
        self._episodes = 0
        self._next = 0
        self._t0 = 0.0
        self._wall_offset = 0.0

    def _on_training_start(self) -> None:
        self._next = (self.model.num_timesteps // self.every + 1) * self.every
        self._t0 = time.time()
        if os.path.isfile(self.path):
            curve = read_curve(self.path)
            if curve["timesteps"].size:
                self._episodes = int(curve["episodes"][-1])
                self._wall_offset = float(curve["wall_time_s"][-1])
        else:
            os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
            with open(self.path, "w", newline="", encoding="utf-8") as fh:
                csv.writer(fh).writerow(CURVE_COLUMNS)

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            ep = info.get("episode")
            if ep is not None:
                self._returns.append(float(ep["r"]))
                self._lengths.append(float(ep["l"]))
        if self.model.num_timesteps >= self._next:
            self.flush()
            self._next = (self.model.num_timesteps // self.every + 1) * self.every
        return True

    def flush(self) -> None:
        """Write a row if episodes ended since the last one."""
        if not self._returns:
            return
        self._episodes += len(self._returns)
        row = (int(self.model.num_timesteps), self._episodes, float(np.mean(self._returns)),
               float(np.std(self._returns)), float(np.mean(self._lengths)),
               round(self._wall_offset + time.time() - self._t0, 3))
        with open(self.path, "a", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(row)
        self._returns.clear()
        self._lengths.clear()

    def _on_training_end(self) -> None:
        self.flush()
