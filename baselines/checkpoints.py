"""Checkpoints of a training run, written atomically: ``checkpoints/ckpt_<timesteps>.zip``
with ``ckpt_<timesteps>_vecnormalize.pkl`` (and optionally the replay buffer) beside it.

Each file is written to a temporary name in the same folder and renamed into
place, VecNormalize statistics before the model, so a checkpoint whose ``.zip``
exists is complete; an interrupted write leaves only a (dot-named) temporary
file, which is removed, never a truncated checkpoint.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import Any

from formation_envs.atomic import atomic_path

CHECKPOINT_DIR = "checkpoints"
_NAME = re.compile(r"^ckpt_(\d+)\.zip$")
REPLAY_BUFFER_FILE = "replay_buffer.pkl"


@dataclass(frozen=True)
class Checkpoint:
    """A complete checkpoint on disk.

    Attributes:
        timesteps: The model's ``num_timesteps`` when it was saved.
        model: Path of the model ``.zip``.
        vecnormalize: Path of its VecNormalize statistics (``None`` if it had none).
    """

    timesteps: int
    model: str
    vecnormalize: str | None


def _vecnormalize_path(model_path: str) -> str:
    return os.path.splitext(model_path)[0] + "_vecnormalize.pkl"


def save_model(model: Any, path: str) -> None:
    """``model.save`` into a temporary file, then rename onto ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        model.save(fh)


def save_vecnormalize(vecnormalize: Any, path: str) -> None:
    """``VecNormalize.save`` into a temporary file, then rename onto ``path``."""
    with atomic_path(path) as tmp:
        vecnormalize.save(tmp)


def save_checkpoint(model: Any, vecnormalize: Any, folder: str, keep: int,
                    replay_buffer: bool = False) -> Checkpoint:
    """Save a checkpoint at the model's current timestep and drop all but the last ``keep``.

    Args:
        model: The SB3 model.
        vecnormalize: Its ``VecNormalize`` wrapper, or ``None``.
        folder: The checkpoint folder.
        keep: Number of checkpoints to keep.
        replay_buffer: Also save the replay buffer of an off-policy model (one
            file, overwritten).
    """
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"ckpt_{int(model.num_timesteps):012d}.zip")
    vn_path = None
    if vecnormalize is not None:
        vn_path = _vecnormalize_path(path)
        save_vecnormalize(vecnormalize, vn_path)
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        with atomic_path(os.path.join(folder, REPLAY_BUFFER_FILE)) as tmp:
            model.save_replay_buffer(tmp)
    save_model(model, path)
    for old in list_checkpoints(folder)[:-keep]:
        for p in (old.model, old.vecnormalize):
            if p is not None and os.path.exists(p):
                os.unlink(p)
    return Checkpoint(int(model.num_timesteps), path, vn_path)


def list_checkpoints(folder: str) -> list[Checkpoint]:
    """The complete checkpoints in ``folder``, oldest first (temporary files ignored)."""
    if not os.path.isdir(folder):
        return []
    out = []
    for name in os.listdir(folder):
        match = _NAME.match(name)
        if match:
            path = os.path.join(folder, name)
            vn = _vecnormalize_path(path)
            out.append(Checkpoint(int(match.group(1)), path, vn if os.path.isfile(vn) else None))
    return sorted(out, key=lambda c: c.timesteps)


def latest_checkpoint(folder: str) -> Checkpoint | None:
    """The newest complete checkpoint, or ``None``."""
    found = list_checkpoints(folder)
    return found[-1] if found else None
