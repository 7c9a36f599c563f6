"""SB3 ``VecNormalize`` statistics in a file that runs no code when it is loaded.

SB3's own ``VecNormalize.save`` pickles the whole wrapper, and unpickling a file can run
any code it holds. This package stores the statistics instead as an ``.npz`` (written by
:func:`formation_envs.atomic.save_npz_atomic`, read with ``np.load(allow_pickle=False)``
by :func:`formation_envs.atomic.load_npz`), tagged ``format`` =
:data:`VECNORMALIZE_FORMAT`:

=================  =======================================================================
``obs_mean``       ``obs_rms.mean``, float64, the observation shape
``obs_var``        ``obs_rms.var``, float64, the observation shape
``obs_count``      ``obs_rms.count``, float64, shape ()
``ret_mean``       ``ret_rms.mean`` (discounted returns), float64, shape ()
``ret_var``        ``ret_rms.var``, float64, shape ()
``ret_count``      ``ret_rms.count``, float64, shape ()
``clip_obs``       observation clip, float64, shape ()
``clip_reward``    reward clip, float64, shape ()
``epsilon``        the variance offset, float64, shape ()
``gamma``          the discount of the return statistics, float64, shape ()
``settings``       a JSON string: ``{"norm_obs": bool, "norm_reward": bool}``
=================  =======================================================================

:func:`load_vecnormalize` builds a fresh ``VecNormalize`` around an env and writes the
arrays back into it, bit for bit. Run directories of earlier versions hold
``vecnormalize.pkl`` (SB3's pickle); they are refused with the conversion command
(``python -m baselines.vecnormalize OLD.pkl``), which unpickles the file once, so run it
only on files you trust.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from formation_envs.atomic import load_npz, save_npz_atomic

from .runs import VECNORMALIZE_FILE

#: The ``format`` tag of a statistics file.
VECNORMALIZE_FORMAT = "formation-envs/vecnormalize/1"
#: A checkpoint's statistics: ``ckpt_<t>.zip`` -> ``ckpt_<t>_vecnormalize.npz``.
CHECKPOINT_SUFFIX = "_vecnormalize.npz"
#: Extension of the pickles of earlier versions.
LEGACY_EXTENSION = ".pkl"

#: Running statistics: ``file entry -> (statistic, attribute)``.
_RMS = {"obs_mean": ("obs_rms", "mean"), "obs_var": ("obs_rms", "var"),
        "obs_count": ("obs_rms", "count"), "ret_mean": ("ret_rms", "mean"),
        "ret_var": ("ret_rms", "var"), "ret_count": ("ret_rms", "count")}
#: Numeric settings, stored as 0-d float64 arrays.
_SCALARS = ("clip_obs", "clip_reward", "epsilon", "gamma")
#: Flags, stored in the ``settings`` JSON.
_FLAGS = ("norm_obs", "norm_reward")


def statistics_path(model_path: str) -> str:
    """Where the statistics of a checkpoint ``ckpt_<t>.zip`` go."""
    return os.path.splitext(model_path)[0] + CHECKPOINT_SUFFIX


def _legacy(path: str) -> str:
    return os.path.splitext(path)[0] + LEGACY_EXTENSION


def find_statistics(model_path: str) -> str | None:
    """The statistics of a model: ``<stem>_vecnormalize.npz`` beside it (checkpoints),
    else ``vecnormalize.npz`` in its folder; ``None`` if it has none.

    Raises:
        ValueError: only the pickle of an earlier version is there (with the command
            that converts it).
    """
    for candidate in (statistics_path(model_path),
                      os.path.join(os.path.dirname(model_path), VECNORMALIZE_FILE)):
        if os.path.isfile(candidate):
            return candidate
        old = _legacy(candidate)
        if os.path.isfile(old):
            raise ValueError(
                f"model: {old} holds VecNormalize statistics as a pickle (written before "
                f"{VECNORMALIZE_FORMAT}), which is not loaded because unpickling can run "
                f"code; if you trust the file, convert it once with: python -m "
                f"baselines.vecnormalize {old}")
    return None


def statistics(vecnormalize: Any) -> dict[str, np.ndarray]:
    """The arrays of the file format (module docstring) of a ``VecNormalize``.

    Raises:
        ValueError: statistics of a dict observation space (not used here).
    """
    if isinstance(vecnormalize.obs_rms, dict):
        raise ValueError("vecnormalize: statistics of dict observations are not supported")
    out = {key: np.array(getattr(getattr(vecnormalize, rms), attr), dtype=np.float64)
           for key, (rms, attr) in _RMS.items()}
    out.update({key: np.array(getattr(vecnormalize, key), dtype=np.float64)
                for key in _SCALARS})
    out["settings"] = np.array(json.dumps({k: bool(getattr(vecnormalize, k)) for k in _FLAGS}))
    return out


def save_vecnormalize(vecnormalize: Any, path: str) -> None:
    """Write the statistics of a ``VecNormalize`` to ``path`` (``.npz``) atomically."""
    save_npz_atomic(path, statistics(vecnormalize), VECNORMALIZE_FORMAT)


def read_statistics(path: str) -> dict[str, Any]:
    """The arrays of a statistics file, ``settings`` decoded (``np.load`` with
    ``allow_pickle=False``: nothing in the file is executed).

    Raises:
        ValueError: missing, corrupt, another kind of file, or entries missing or of
            the wrong shape.
    """
    what = "VecNormalize statistics"
    try:
        arrays = load_npz(path, VECNORMALIZE_FORMAT, what)
    except ValueError as exc:  # reported as bad input from here (baselines.cli.is_user_error)
        raise ValueError(f"model: {exc}") from exc
    missing = [k for k in (*_RMS, *_SCALARS, "settings") if k not in arrays]
    if missing:
        raise ValueError(f"model: {what} file {path!r}: missing {', '.join(missing)}")
    out: dict[str, Any] = {}
    for key in (*_RMS, *_SCALARS):
        value = arrays[key]
        if value.dtype != np.float64:
            raise ValueError(f"model: {what} file {path!r}: {key} is {value.dtype}, expected float64")
        out[key] = value
    for key in ("obs_count", "ret_mean", "ret_var", "ret_count", *_SCALARS):
        if out[key].shape != ():
            raise ValueError(f"model: {what} file {path!r}: {key} has shape {out[key].shape}, "
                             "expected ()")
    if out["obs_var"].shape != out["obs_mean"].shape:
        raise ValueError(f"model: {what} file {path!r}: obs_var has shape {out['obs_var'].shape}, "
                         f"obs_mean {out['obs_mean'].shape}")
    try:
        settings = json.loads(str(arrays["settings"]))
    except ValueError as exc:
        raise ValueError(f"model: {what} file {path!r}: settings is not JSON ({exc})") from exc
    if not isinstance(settings, dict) or any(not isinstance(settings.get(k), bool)
                                             for k in _FLAGS):
        raise ValueError(f"model: {what} file {path!r}: settings must give {' and '.join(_FLAGS)} "
                         "as true or false")
    out.update({k: settings[k] for k in _FLAGS})
    return out


def load_vecnormalize(path: str, venv: Any, training: bool = False) -> Any:
    """A ``VecNormalize`` around ``venv`` with the statistics saved at ``path``.

    Args:
        path: A file written by :func:`save_vecnormalize`.
        venv: The env to wrap (its observations must have the statistics' shape).
        training: Keep updating the statistics (resumed training) or freeze them.

    Raises:
        ValueError: an unreadable file, or statistics of another observation shape.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    stats = read_statistics(path)
    shape = getattr(venv.observation_space, "shape", None)
    if stats["obs_mean"].shape != shape:
        raise ValueError(f"model: the VecNormalize statistics {path} are for observations of "
                         f"shape {stats['obs_mean'].shape}, the env gives {shape}")
    vn = VecNormalize(venv, training=training, norm_obs=stats["norm_obs"],
                      norm_reward=stats["norm_reward"], clip_obs=float(stats["clip_obs"]),
                      clip_reward=float(stats["clip_reward"]), gamma=float(stats["gamma"]),
                      epsilon=float(stats["epsilon"]))
    for key, (rms, attr) in _RMS.items():
        value = stats[key]
        setattr(getattr(vn, rms), attr, float(value) if attr == "count" else value.copy())
    return vn


def convert_pickle(path: str, out: str | None = None) -> str:
    """Convert the ``VecNormalize`` pickle of an earlier version (``vecnormalize.pkl``,
    ``ckpt_<t>_vecnormalize.pkl``) into this module's format beside it; returns the new
    path. This unpickles ``path`` (it can run code): only for files you trust.

    Raises:
        ValueError: not a VecNormalize pickle.
    """
    import pickle

    from stable_baselines3.common.vec_env import VecNormalize

    with open(path, "rb") as fh:
        vn = pickle.load(fh)  # the explicit conversion of a trusted file
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"vecnormalize: {path} holds a {type(vn).__name__}, not a VecNormalize")
    target = out or os.path.splitext(path)[0] + ".npz"
    save_vecnormalize(vn, target)
    return target


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m baselines.vecnormalize OLD.pkl ...``: convert pickles of earlier versions."""
    from .cli import ArgumentParser, run

    parser = ArgumentParser(
        prog="python -m baselines.vecnormalize",
        description="Convert VecNormalize pickles of earlier versions (vecnormalize.pkl) into "
                    "vecnormalize.npz. Unpickling runs code: convert only files you trust.")
    parser.add_argument("paths", nargs="+", metavar="PKL", help="the pickles to convert")

    def convert(args: Any) -> int:
        for path in args.paths:
            print(f"wrote {convert_pickle(path)}")
        return 0

    return run(convert, parser, argv)


if __name__ == "__main__":
    sys.exit(main())
