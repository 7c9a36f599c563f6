"""Artefact files: atomic writes, and ``.npz`` files that carry a format tag.

Every file the package or ``baselines`` writes goes through :func:`atomic_path`: write to
a temporary file beside the target, fsync, then ``os.replace``. An interrupted write
(crash, Ctrl-C, full disk) leaves the previous file, or none, never a truncated one;
the temporary file is removed on failure.

Each kind of ``.npz`` artefact has its own tag in a ``format`` entry
(``"formation-envs/<kind>/<version>"``, e.g. :data:`TRAJECTORY_FORMAT`), checked by
:func:`load_npz`, so one kind is never read as another.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from typing import Any

import numpy as np

#: One episode (:meth:`formation_envs.rollout.Trajectory.save`).
TRAJECTORY_FORMAT = "formation-envs/trajectory/1"
#: A batch of episodes with a leading episode axis (``baselines.rollout.Rollout.save``).
ROLLOUT_FORMAT = "formation-envs/rollout/1"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary name keeps ``path``'s extension (libraries that choose a
    format by extension, e.g. matplotlib, still work) and starts with a dot.

    Example:
        ``with atomic_path("model.zip") as tmp: model.save(tmp)``
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    base, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{base}.", suffix=f".tmp{ext}")
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the usual mode
    try:
        yield tmp
        with open(tmp, "rb") as fh:  # flush the data to disk before the rename
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON atomically; NaN or inf raise ``ValueError``."""
    write_text_atomic(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def save_npz_atomic(path: str | os.PathLike[str], arrays: dict[str, np.ndarray],
                    format_tag: str) -> None:
    """``np.savez_compressed`` of ``arrays`` plus ``format = format_tag``, atomically."""
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, format=np.array(format_tag), **arrays)


def load_npz(path: str | os.PathLike[str], format_tag: str, what: str) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` artefact written with ``format_tag``.

    Files written before the tags (a ``format_version`` entry of 1) are read as the
    kind ``what`` names.

    Raises:
        ValueError: missing, corrupt or truncated file, another kind of file, or another
            version (the message says which).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{what} file {path!r}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile.BadZipFile, EOFError, OSError, ValueError, ...
        raise ValueError(
            f"{what} file {path!r}: corrupt or truncated ({type(exc).__name__}: {exc})"
        ) from exc
    tag = arrays.pop("format", None)
    legacy = arrays.pop("format_version", None)
    if tag is None and legacy is not None:
        if int(legacy) != 1:
            raise ValueError(f"{what} file {path!r}: format version {int(legacy)} is not "
                             f"supported (this formation-envs reads {format_tag})")
        return arrays
    if tag is None:
        raise ValueError(f"{what} file {path!r}: not a formation-envs {what} file")
    if str(tag) != format_tag:
        raise ValueError(f"{what} file {path!r}: holds {str(tag)!r}, expected {format_tag!r}")
    return arrays
