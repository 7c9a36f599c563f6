"""Record the golden trajectories that ``tests/test_golden_trajectories.py`` replays.

Origin: the files ``tests/data/golden_<scenario>_<policy>.npz`` were recorded
from the pure-numpy simulator of commit ``2672753`` (the last revision before the simulator's
rewrite in numba), checked out in a separate worktree so that uncommitted edits
in the main working tree could not leak into them::

    git worktree add /tmp/golden-src 2672753
    PYTHONPATH=/tmp/golden-src python tests/data/make_golden.py

Each file holds one scenario (every name in ``formation_envs.scenarios.names()``)
under one policy, in float64 (``precision="float64"``, ``observation.dtype =
"float64"``), started by ``FormationSim(config, num_envs=1, seed=0)``, for
:data:`STEPS` steps or up to the step on which the episode ends:

* ``expert``: the closed loop of Algorithm III.1, controls from ``ExpertPolicy(sim).controls(sim.observe())``;
* ``random``: normalised actions drawn once from ``default_rng(ACTION_SEED)``,
  uniform in ``[-1, 1]``, stored in the file (replay needs no random generator);
  the physical controls are ``action * (v_max, omega_max)``.

Arrays (``T`` steps, ``m`` robots): ``initial_pose (m, 3)``, ``poses (T+1, m, 3)``
(x [m], y [m], phi [rad]), ``xt (T+1, m, 2)`` references in the leader frame [m],
``s0 (T+1,)`` leader path parameter, ``controls (T, m, 2)`` applied (saturated)
controls (v [m/s], omega [rad/s]), ``actions (T, m, 2)`` (random policy only),
``terminated``/``truncated`` flags of the last step, and ``meta``, a JSON string
with the format tag :data:`FORMAT`, the source commit, the date, the generator
command, the scenario, the policy and the config overrides.

Why and when to regenerate: the goldens pin today's numerics so that a rewrite
(numba, new integrator layout, refactors) can prove it changed nothing. If a
golden test fails, either the change is a regression (fix it) or it is a
deliberate change of the dynamics, the expert, the start state or the episode
end; then document the change (what and why, in the commit message and the
docs), regenerate from the new committed revision in a clean worktree as
above (with that revision's hash), and commit the new files together with the
change. Never regenerate from a dirty tree: the script refuses to.
"""

from __future__ import annotations

import datetime
import json
import os
import subprocess
import sys

import numpy as np

import formation_envs
from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.sim import FormationSim

#: Format tag stored in every file's metadata.
FORMAT = "formation-envs/golden-trajectory/1"
#: Steps recorded per trajectory (fewer when the episode ends first).
STEPS = 300
#: Seed of ``FormationSim`` (start noise).
SIM_SEED = 0
#: Seed of the random policy's action generator (an arbitrary fixed number).
ACTION_SEED = 20011201
#: Overrides applied to every scenario.
OVERRIDES = {"precision": "float64", "observation": {"dtype": "float64"}}
POLICIES = ("expert", "random")
OUT_DIR = os.path.dirname(os.path.abspath(__file__))
COMMAND = "PYTHONPATH=/tmp/golden-src python tests/data/make_golden.py"


def source_commit() -> str:
    """Hash of the revision ``formation_envs`` is imported from; refuse a dirty package."""
    src = os.path.dirname(os.path.abspath(formation_envs.__file__))
    commit = subprocess.run(["git", "-C", src, "rev-parse", "HEAD"], check=True,
                            capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", src, "status", "--porcelain", "--", "."], check=True,
                           capture_output=True, text=True).stdout.strip()
    if dirty:
        sys.exit(f"make_golden: {src} has uncommitted changes; record from a clean worktree "
                 f"(see the module docstring):\n{dirty}")
    return commit


def record(name: str, policy: str) -> dict[str, np.ndarray]:
    """Run one scenario under one policy and return the arrays to store."""
    cfg = scenarios.get(name, **OVERRIDES)
    sim = FormationSim(cfg, num_envs=1, seed=SIM_SEED)
    m = cfg.m
    actions = None
    if policy == "random":
        rng = np.random.default_rng(ACTION_SEED)
        actions = rng.uniform(-1.0, 1.0, size=(STEPS, m, 2))
        scale = np.array([cfg.v_max, cfg.omega_max])
    poses, xt, s0, controls = [sim.pose[0].copy()], [sim.xt[0].copy()], [sim.s0[0]], []
    terminated = truncated = False
    for k in range(STEPS):
        u = ExpertPolicy(sim).controls(sim.observe()) if policy == "expert" else (actions[k] * scale)[None]
        result = sim.step(u)
        poses.append(sim.pose[0].copy())
        xt.append(sim.xt[0].copy())
        s0.append(sim.s0[0])
        controls.append(sim.controls[0].copy())
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        if terminated or truncated:
            break
    out = {
        "initial_pose": poses[0],
        "poses": np.array(poses),
        "xt": np.array(xt),
        "s0": np.array(s0),
        "controls": np.array(controls),
        "terminated": np.array(terminated),
        "truncated": np.array(truncated),
    }
    if actions is not None:
        out["actions"] = actions[: len(controls)]
    return out


def main() -> None:
    commit = source_commit()
    date = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    os.makedirs(OUT_DIR, exist_ok=True)
    total = 0
    for name in scenarios.names():
        for policy in POLICIES:
            arrays = record(name, policy)
            meta = {
                "format": FORMAT, "source_commit": commit, "date": date, "command": COMMAND,
                "scenario": name, "policy": policy, "overrides": OVERRIDES,
                "sim_seed": SIM_SEED, "steps": int(arrays["controls"].shape[0]),
                "action_seed": ACTION_SEED if policy == "random" else None,
                "numpy": np.__version__,
            }
            path = os.path.join(OUT_DIR, f"golden_{name}_{policy}.npz")
            np.savez_compressed(path, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
            size = os.path.getsize(path)
            total += size
            print(f"{path}: {meta['steps']} steps, {size / 1024:.1f} KiB")
    print(f"total {total / 1024:.1f} KiB from {formation_envs.__file__} at {commit}")


if __name__ == "__main__":
    main()
