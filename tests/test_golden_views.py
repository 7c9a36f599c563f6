"""View-level goldens: every public view must reproduce what commit 3f2e0df returned.

The files ``tests/data/views/<case>.npz`` were recorded by
``tests/data/make_golden_views.py`` from commit 3f2e0df (before issue 17's rewrite of the
simulator, with ``ProceduralSim`` still beside the compiled core), through
``gymnasium.make``, ``gymnasium.make_vec``, the SB3 VecEnv and the PettingZoo ParallelEnv:
float32 runs, the test split's noise and drift, every reward term, episode ends and
autoresets (with the SB3 ``terminal_observation``), the residual action mode and
``procedural`` tasks on both splits. The replay feeds each case's stored actions to a
freshly built view and compares every observation, reward, flag and numeric info.

Tolerances: float64 cases agree to ``1e-9 (1 + |x|)`` (far above float64 rounding, far
below any change of the model); float32 cases are compared with their own float32
recording to ``1e-5 (1 + |x|)`` (a few float32 ulps at the recorded magnitudes: a
refactor that keeps the arithmetic passes bit for bit, one that changes a formula
does not). Procedural task parameters (JSON) agree to 1e-12 in every number.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys

import numpy as np
import pytest

from formation_envs import ExpertPolicy

DATA = pathlib.Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
import make_golden_views as mgv  # noqa: E402

FILES = sorted((DATA / "views").glob("*.npz"))
#: Reward terms added after the goldens were recorded. Their default weight is 0 and no
#: recorded case sets it, so a replay must report them as exactly 0 where the recording
#: has no key (tests/test_presets.py checks the ``intervention`` term against the
#: standalone certificate).
ADDED_TERMS = ("intervention",)


def _load(path: pathlib.Path) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays.pop("meta")))
    assert meta["format"] == mgv.FORMAT, f"{path}: unknown format {meta['format']!r}"
    return meta, arrays


def _case(meta: dict) -> mgv.Case:
    fields = dict(meta["case"])
    fields["seeds"] = tuple(fields["seeds"])
    return mgv.Case(**fields)


def _float32(case: mgv.Case) -> bool:
    """A case simulated or observed in float32 (the observation dtype's default)."""
    return (case.overrides.get("precision") == "float32"
            or case.overrides.get("observation", {}).get("dtype", "float32") == "float32")


def _tolerance(case: mgv.Case) -> float:
    return 1e-5 if _float32(case) else 1e-9


def _compare(label: str, got: np.ndarray, want: np.ndarray, tol: float) -> None:
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    assert got.shape == want.shape, f"{label}: shape {got.shape}, golden {want.shape}"
    same_nan = np.isnan(got) == np.isnan(want)
    assert same_nan.all(), f"{label}: NaN pattern differs at {np.argwhere(~same_nan)[0]}"
    diff = np.abs(np.nan_to_num(got - want, nan=0.0, posinf=0.0, neginf=0.0))
    bad = diff > tol * (1.0 + np.abs(np.nan_to_num(want, posinf=0.0, neginf=0.0)))
    if bad.any():
        first = tuple(np.argwhere(bad)[0])
        raise AssertionError(
            f"{label} differs from the golden at index {first} (axis 0: step): got "
            f"{got[first]!r}, golden {want[first]!r}, max |diff| {diff.max():.3e} (tol {tol:g}). "
            "If the change is deliberate, document it and regenerate from a clean worktree "
            "(tests/data/make_golden_views.py); otherwise it is a regression.")


def _numbers_close(a, b, path: str = "") -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), f"task{path}: keys {sorted(a)} vs golden {sorted(b)}"
        for k in a:
            _numbers_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"task{path}: length {len(a)} vs golden {len(b)}"
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _numbers_close(x, y, f"{path}[{k}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12), f"task{path}: {a} vs golden {b}"
    else:
        assert a == b, f"task{path}: {a!r} vs golden {b!r}"


def test_view_goldens_cover_the_issue_17_list():
    names = {p.stem for p in FILES}
    assert names == {c.name for c in mgv.CASES}, "recorded files and CASES differ"
    cases = list(mgv.CASES)
    assert {c.view for c in cases} == {"gym", "vec", "sb3", "parallel"}
    assert any(c.overrides.get("precision") == "float32" for c in cases)
    assert any(c.overrides.get("split") == "test" for c in cases)
    assert any(c.overrides.get("action_mode") == "residual" for c in cases)
    procedural = [c for c in cases if c.scenario == "procedural"]
    assert {c.overrides.get("split", "train") for c in procedural} == {"train", "test"}
    assert sum(len(c.seeds) for c in procedural) >= 6
    total = sum(p.stat().st_size for p in FILES)
    assert total < 3 * 1024**2


def test_view_goldens_exercise_every_term_and_episode_end():
    """The recorded runs are not vacuous: every reward term is nonzero somewhere, the
    episodes end in each way, and the SB3 case stores terminal observations."""
    from formation_envs.rewards import REWARD_TERMS

    live, terminated, truncated, terminal = set(), 0, 0, 0
    for path in FILES:
        _, g = _load(path)
        for key, v in g.items():
            if key.startswith("info_reward_") and np.any(v != 0):
                live.add(key[len("info_reward_"):].rsplit("_", 1)[0])
            if key.startswith("terminated_"):
                terminated += int(v.sum())
            if key.startswith("truncated_"):
                truncated += int(v.sum())
            if key.startswith("terminal_"):
                terminal += int(np.isfinite(v).all(axis=-1).sum())
    assert live == set(REWARD_TERMS) - set(ADDED_TERMS)
    assert terminated > 0 and truncated > 0 and terminal > 0


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_view_golden_replays(path):
    meta, g = _load(path)
    case = _case(meta)
    tol = _tolerance(case)
    env = mgv.make_view(case)
    rng = np.random.default_rng(0)  # unused: the stored actions are replayed
    try:
        for k, seed in enumerate(case.seeds):
            got = mgv.run_episode(case, env, seed, rng, actions_in=g[f"actions_{k}"])
            want = {key[: -len(f"_{k}")]: v for key, v in g.items() if key.endswith(f"_{k}")}
            added = {key for key in set(got) - set(want)
                     if any(key.startswith(f"info_reward_{t}") for t in ADDED_TERMS)}
            for key in added:
                assert not np.any(got[key]), f"{case.name}/{k}: {key} is not 0"
            assert set(got) - added == set(want), \
                f"{case.name}: keys {sorted((set(got) - added) ^ set(want))}"
            for key in want:
                if key == "task":
                    _numbers_close(json.loads(str(got[key])), json.loads(str(want[key])))
                elif want[key].dtype == bool:
                    assert np.array_equal(got[key], want[key]), f"{case.name}/{k}: {key} flags"
                else:
                    _compare(f"{case.name}/{k}: {key}", got[key], want[key], tol)
            if case.policy == "expert":  # the expert computes the stored actions
                expert = ExpertPolicy(env)
                dtype = np.float32 if _float32(case) else np.float64
                obs = want["obs"][:-1].astype(dtype)
                actions = np.stack([expert.predict(o)[0] for o in obs])
                _compare(f"{case.name}/{k}: expert actions", actions, want["actions"], tol)
    finally:
        env.close()


def test_view_golden_check_detects_a_change():
    """The comparison is not vacuous: a 1e-8 nudge of one recorded observation is caught."""
    _, g = _load(DATA / "views" / "gym_triangle_test_expert.npz")
    nudged = g["obs_0"].copy()
    nudged[40, 3] += 1e-8 * (1.0 + abs(nudged[40, 3]))
    _compare("obs", g["obs_0"], g["obs_0"], 1e-9)
    with pytest.raises(AssertionError, match="regenerate"):
        _compare("obs", nudged, g["obs_0"], 1e-9)
