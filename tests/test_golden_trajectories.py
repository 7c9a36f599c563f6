"""Golden trajectories: today's simulator must reproduce the recorded numpy simulator.

The files ``tests/data/golden_<scenario>_<policy>.npz`` were recorded by
``tests/data/make_golden.py`` from commit 2672753 (the pure-numpy simulator, before its rewrite in numba),
in float64, for every scenario under the expert closed loop and under a stored
random action sequence. Replaying them through the current ``FormationSim``
checks that the start state, the robots' exact arcs, the leader and reference
dynamics, the expert's controls and the episode end are unchanged, to 1e-9 m
and 1e-9 rad over ~300 steps (far above float64 rounding, ~1e-15, and far below
any modelling change: one step of a different integrator moves the references
by ~1e-6 m or more).

One fragile point is known: at reset the references start on the robots, and
where ``p0 + xt - x`` does not cancel exactly (octagon_circle: rho ~ 4e-17 m)
the expert's first bearing error is the direction of a rounding residue (up to
+-pi; the law is discontinuous at rho = 0). A rewrite that rounds that sum
differently changes the first expert controls there; the failure message then
points at step 0.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.sim import FormationSim

GOLDEN_DIR = pathlib.Path(__file__).parent / "data"
FORMAT = "formation-envs/golden-trajectory/1"
POLICIES = ("expert", "random")
#: Agreement required of positions and references [m], headings [rad], s0.
ATOL = 1e-9
#: Controls: ``|du| <= ATOL * (1 + |u|)`` [m/s, rad/s].
REGENERATE = (
    "If this change is deliberate, document it (commit message and docs: what changed and "
    "why) and regenerate the goldens from the new committed revision in a clean worktree, "
    "as tests/data/make_golden.py's docstring says; otherwise it is a regression."
)


def _load(name: str, policy: str) -> tuple[dict, dict[str, np.ndarray]]:
    path = GOLDEN_DIR / f"golden_{name}_{policy}.npz"
    assert path.exists(), f"missing golden {path}; run tests/data/make_golden.py"
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays.pop("meta")))
    assert meta["format"] == FORMAT, f"{path}: unknown format {meta['format']!r}"
    return meta, arrays


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _check(label: str, step: int, got: np.ndarray, want: np.ndarray, angle_cols=None,
           scaled: bool = False) -> None:
    diff = np.asarray(got, dtype=np.float64) - want
    if angle_cols is not None:
        diff[..., angle_cols] = _wrap(diff[..., angle_cols])
    tol = ATOL * (1.0 + np.abs(want)) if scaled else ATOL
    bad = np.abs(diff) > tol
    if bad.any():
        hint = ("\nOnly the first expert controls differ: check how the expert treats "
                "rho ~ 0 at reset (see the module docstring)." if step == 0 and
                "expert controls" in label else "")
        raise AssertionError(
            f"{label} differs from the golden at step {step}: max |diff| = "
            f"{np.abs(diff).max():.3e} (tolerance {ATOL:g}).\n{REGENERATE}{hint}"
        )


def _recorded() -> list[tuple[str, str]]:
    """``(scenario, policy)`` of every golden file (the scenarios of the recorded revision)."""
    out = []
    for path in sorted(GOLDEN_DIR.glob("golden_*.npz")):
        stem = path.stem.removeprefix("golden_")
        name, _, policy = stem.rpartition("_")
        out.append((name, policy))
    return out


RECORDED = _recorded()


def test_goldens_cover_the_recorded_scenarios_with_both_policies():
    # the eight scenarios of 2672753; scenarios added later have no pre-rewrite golden
    names = {n for n, _ in RECORDED}
    assert {"triangle", "triangle_obstacle"} <= names and len(names) >= 8
    assert set(RECORDED) == {(n, p) for n in names for p in POLICIES}
    assert names <= set(scenarios.names()), "a recorded scenario was removed or renamed"
    total = sum(p.stat().st_size for p in GOLDEN_DIR.glob("golden_*.npz"))
    assert total < 2 * 1024**2  # the goldens stay a small part of the repository


@pytest.mark.parametrize("name,policy", RECORDED)
def test_golden_trajectory_replays(name, policy):
    meta, g = _load(name, policy)
    cfg = scenarios.get(name, **meta["overrides"])
    sim = FormationSim(cfg, num_envs=1, seed=meta["sim_seed"])
    label = f"{name}/{policy}"
    _check(f"{label}: initial pose", 0, sim.pose[0], g["initial_pose"], angle_cols=2)
    steps = g["controls"].shape[0]
    assert steps == meta["steps"]
    scale = np.array([cfg.v_max, cfg.omega_max])
    result = None
    for k in range(steps):
        _check(f"{label}: poses", k, sim.pose[0], g["poses"][k], angle_cols=2)
        _check(f"{label}: references xt", k, sim.xt[0], g["xt"][k])
        _check(f"{label}: s0", k, sim.s0[0], g["s0"][k])
        if policy == "expert":
            u = ExpertPolicy(sim).controls(sim.observe())
            _check(f"{label}: expert controls", k, u[0], g["controls"][k], scaled=True)
        else:
            u = (g["actions"][k] * scale)[None]
        result = sim.step(u)
        _check(f"{label}: applied controls", k, sim.controls[0], g["controls"][k], scaled=True)
        ended = bool(result.terminated[0] or result.truncated[0])
        if k < steps - 1 and ended:
            raise AssertionError(f"{label}: the episode ended at step {k + 1}, the golden at "
                                 f"{steps}.\n{REGENERATE}")
    _check(f"{label}: poses", steps, sim.pose[0], g["poses"][steps], angle_cols=2)
    _check(f"{label}: references xt", steps, sim.xt[0], g["xt"][steps])
    _check(f"{label}: s0", steps, sim.s0[0], g["s0"][steps])
    assert bool(result.terminated[0]) == bool(g["terminated"]), f"{label}: terminated flag"
    assert bool(result.truncated[0]) == bool(g["truncated"]), f"{label}: truncated flag"


def test_golden_check_detects_a_change():
    """The comparison is not vacuous: a 1e-8 m nudge of one reference is caught."""
    meta, g = _load("triangle", "random")
    cfg = scenarios.get("triangle", **meta["overrides"])
    sim = FormationSim(cfg, num_envs=1, seed=meta["sim_seed"])
    scale = np.array([cfg.v_max, cfg.omega_max])
    for k in range(20):
        sim.step((g["actions"][k] * scale)[None])
    nudged = g["xt"][20].copy()
    nudged[0, 0] += 1e-8
    _check("xt", 20, sim.xt[0], g["xt"][20])
    with pytest.raises(AssertionError, match="regenerate"):
        _check("xt", 20, sim.xt[0], nudged)
