"""The run layer every training framework shares: the run directory, ``run.json``, resume
detection, checkpoint names, the learning curve, and atomic file and folder writes.

A run directory (``python -m baselines.train --run-dir RUN``; SB3 and RLlib alike)::

    config.yaml                  the resolved config of the run (CONFIG_COPY)
    run.json                     what the run is and how far it got (RUN_FILE, read by evaluate)
    learning_curve.csv           episode returns over timesteps (CURVE_FILE, CURVE_COLUMNS)
    checkpoints/ckpt_<t>...      the last K checkpoints, named by their timestep
    tb/                          TensorBoard logs
    evaluation/                  the final evaluation of the model and the expert
    comparison.json, comparison.md
    model.zip, vecnormalize.npz  SB3: the final model and its VecNormalize statistics
    model/                       RLlib: the final modules

Every file is written through :mod:`formation_envs.atomic` (temporary file beside the
target, fsync, rename) and every checkpoint folder through :func:`atomic_dir`, so an
interrupted write never leaves a truncated file or a half checkpoint. What this layer
writes (JSON, CSV, YAML) runs no code when it is read.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import io
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from formation_envs.atomic import write_json_atomic, write_text_atomic

#: Version of the ``run.json`` layout.
RUN_SCHEMA_VERSION = 1
#: The file that describes a run (algorithm, scenario, seed, progress, status).
RUN_FILE = "run.json"
#: The resolved config of the run.
CONFIG_COPY = "config.yaml"
#: Episode returns over timesteps.
CURVE_FILE = "learning_curve.csv"
#: Behaviour-cloning losses per epoch (SB3: ``bc``, ``--init-from-expert``).
BC_HISTORY_FILE = "bc_history.csv"
#: Folder of the final evaluation of the model and the expert.
EVAL_DIR = "evaluation"
#: Folder of the checkpoints.
CHECKPOINT_DIR = "checkpoints"
#: Folder of the TensorBoard logs.
TB_DIR = "tb"
#: The final SB3 model.
MODEL_FILE = "model.zip"
#: Its VecNormalize statistics (:mod:`baselines.vecnormalize`; ``vecnormalize.pkl`` before).
VECNORMALIZE_FILE = "vecnormalize.npz"
#: The final RLlib modules (a MultiRLModule checkpoint).
RLLIB_MODEL_DIR = "model"
#: The observation filter of an RLlib model (inside its ``model/``; an ``.npz``).
RLLIB_FILTER_FILE = "observation_filter.npz"
#: Frameworks a run may be trained with; ``run.json`` without ``framework`` is SB3.
FRAMEWORKS = ("sb3", "rllib")

#: Columns of ``learning_curve.csv``.
CURVE_COLUMNS = ("timesteps", "episodes", "ep_return_mean", "ep_return_std", "ep_length_mean",
                 "wall_time_s")

_CHECKPOINT = re.compile(r"^ckpt_(\d+)(.*)$")


def now() -> str:
    """The current UTC time, ``2025-01-01T12:00:00Z``."""
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


# -- run.json ---------------------------------------------------------------------------------


def read_run_file(run_dir: str) -> dict[str, Any] | None:
    """The ``run.json`` of a run directory, or ``None`` if absent.

    Raises:
        ValueError: the file exists but is not a JSON object.
    """
    path = os.path.join(run_dir, RUN_FILE)
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"model: cannot read {path} ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"model: {path} is not a run description")
    return data


def framework_of_run(info: Mapping[str, Any] | None) -> str:
    """The framework a ``run.json`` was trained with (``sb3`` when it does not say)."""
    return str((info or {}).get("framework") or "sb3")


class Run:
    """A training run directory (layout: the module docstring)."""

    def __init__(self, path: str) -> None:
        self.path = os.path.abspath(path)

    def file(self, *parts: str) -> str:
        """A path inside the run directory."""
        return os.path.join(self.path, *parts)

    @property
    def checkpoints(self) -> str:
        """The checkpoint folder."""
        return self.file(CHECKPOINT_DIR)

    def exists(self) -> bool:
        """Whether the directory already holds a run (a ``run.json``)."""
        return os.path.isfile(self.file(RUN_FILE))

    def info(self) -> dict[str, Any]:
        """The run's ``run.json``.

        Raises:
            ValueError: there is none (nothing to resume), or it is not a JSON object.
        """
        data = read_run_file(self.path)
        if data is None:
            raise ValueError(f"run-dir: {self.path} has no {RUN_FILE} (nothing to resume)")
        return data

    def write_info(self, info: Mapping[str, Any]) -> None:
        """Write ``run.json`` atomically, stamped ``updated``."""
        write_json_atomic(self.file(RUN_FILE), {**info, "updated": now()})

    def create(self, config_text: str) -> None:
        """Start a fresh run: the directory and its ``config.yaml``.

        Raises:
            ValueError: the directory already holds a run.
        """
        if self.exists():
            raise ValueError(f"run-dir: {self.path} already holds a run; pass --resume to "
                             "continue it or choose another --run-dir")
        os.makedirs(self.path, exist_ok=True)
        write_text_atomic(self.file(CONFIG_COPY), config_text)

    def start_info(self, cfg: Mapping[str, Any], scenario: str, overrides: Any,
                   **fields: Any) -> dict[str, Any]:
        """The ``run.json`` of a fresh run: the fields every framework writes, then
        ``fields`` (framework-specific ones, or changes of the defaults)."""
        info: dict[str, Any] = {
            "schema_version": RUN_SCHEMA_VERSION, "algo": cfg["algo"], "model_algo": cfg["algo"],
            "scenario": scenario, "overrides": overrides, "seed": cfg["seed"],
            "timesteps": cfg["timesteps"], "num_timesteps": 0, "init_from_expert": False,
            "config": CONFIG_COPY, "status": "running", "created": now(), "wall_time_s": 0.0,
        }
        info.update(fields)
        return info


# -- checkpoints --------------------------------------------------------------------------------


def checkpoint_path(folder: str, timesteps: int, suffix: str = "") -> str:
    """``folder/ckpt_<timesteps, 12 digits><suffix>`` (``.zip`` for SB3, none for a folder)."""
    return os.path.join(folder, f"ckpt_{int(timesteps):012d}{suffix}")


def list_checkpoints(folder: str, suffix: str = "",
                     complete: Callable[[str], bool] = os.path.exists) -> list[tuple[int, str]]:
    """``(timesteps, path)`` of the complete checkpoints ``ckpt_<t><suffix>`` in ``folder``,
    oldest first. Temporary files and folders (dot-named) never match."""
    if not os.path.isdir(folder):
        return []
    out = []
    for name in os.listdir(folder):
        match = _CHECKPOINT.match(name)
        path = os.path.join(folder, name)
        if match and match.group(2) == suffix and complete(path):
            out.append((int(match.group(1)), path))
    return sorted(out)


def next_due(timesteps: int, every: int) -> int:
    """The first multiple of ``every`` after ``timesteps`` (when the next row or checkpoint
    is due)."""
    return (int(timesteps) // every + 1) * every


# -- atomic writes --------------------------------------------------------------------------


@contextlib.contextmanager
def atomic_dir(path: str) -> Iterator[str]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``.

    An interrupted write leaves ``path`` as it was (a checkpoint folder that exists is
    complete); the temporary folder is removed. An existing ``path`` is moved aside, the
    new folder renamed into place, then the old one deleted.
    """
    path = os.path.abspath(path)
    parent = os.path.dirname(path)
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(dir=parent, prefix=f".{os.path.basename(path)}.", suffix=".tmp")
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes 0700 folders; give the usual mode
    try:
        yield tmp
        old = None
        if os.path.exists(path):
            old = tempfile.mkdtemp(dir=parent, prefix=f".{os.path.basename(path)}.", suffix=".old")
            os.rename(path, os.path.join(old, "x"))
        os.rename(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


def write_csv_atomic(path: str, rows: Sequence[Mapping[str, Any]],
                     columns: Sequence[str] | None = None) -> None:
    """Write ``rows`` as CSV atomically (columns: ``columns``, else every key in order of
    appearance); nothing is written for no rows and no columns."""
    keys = list(columns or ())
    if not keys:
        for row in rows:
            keys += [k for k in row if k not in keys]
    if not keys:
        return
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, buf.getvalue())


# -- the learning curve -----------------------------------------------------------------------


def _read_rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def read_curve(path: str) -> dict[str, np.ndarray]:
    """``column -> array`` of a learning-curve CSV (empty arrays if it has no rows).

    Raises:
        ValueError: missing or malformed file.
    """
    try:
        rows = _read_rows(path)
    except OSError as exc:
        raise ValueError(f"learning curve: cannot read {path!r} ({exc})") from exc
    try:
        return {c: np.array([float(r[c]) for r in rows]) for c in CURVE_COLUMNS}
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"learning curve: {path!r} is malformed ({exc})") from exc


def truncate_curve(path: str, timesteps: int) -> None:
    """Drop learning-curve rows after ``timesteps`` (resuming from an older checkpoint)."""
    if not os.path.isfile(path):
        return
    rows = _read_rows(path)
    kept = [r for r in rows if int(float(r["timesteps"])) <= timesteps]
    if len(kept) != len(rows):
        write_csv_atomic(path, kept, CURVE_COLUMNS)


class LearningCurve:
    """``learning_curve.csv``: one row every ``every`` timesteps, appended, so a resumed
    run continues its curve (:func:`truncate_curve` first drops the rows after the
    checkpoint it resumes from).

    Both frameworks write it: SB3 with the mean and std of the robot-episodes that ended
    since the previous row, RLlib with its windowed per-robot return (no spread: ``nan``).

    Args:
        path: The CSV file (created with its header if missing).
        every: Interval [timesteps].
        timesteps: The run's timestep count now (the first row is due at the next
            multiple of ``every``).
        wall_offset: Wall time the run spent before this session [s] (added to the
            session's own in ``wall_time_s``).
    """

    def __init__(self, path: str, every: int, timesteps: int = 0,
                 wall_offset: float = 0.0) -> None:
        self.path, self.every = path, int(every)
        self.wall_offset = float(wall_offset)
        self.next = next_due(timesteps, self.every)
        #: ``episodes`` of the last row (0 for an empty curve).
        self.episodes = 0
        if os.path.isfile(path):
            curve = read_curve(path)
            if curve["timesteps"].size:
                self.episodes = int(curve["episodes"][-1])
        else:
            write_csv_atomic(path, [], CURVE_COLUMNS)

    def due(self, timesteps: int) -> bool:
        """Whether a row is due at ``timesteps``."""
        return timesteps >= self.next

    def add(self, timesteps: int, episodes: int, return_mean: float, return_std: float,
            length_mean: float | None, wall: float) -> None:
        """Append a row (``wall``: seconds since this session started) and schedule the next."""
        row = (int(timesteps), int(episodes), float(return_mean), float(return_std),
               length_mean, round(self.wall_offset + wall, 3))
        with open(self.path, "a", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(row)
        self.episodes = int(episodes)
        self.next = next_due(timesteps, self.every)

