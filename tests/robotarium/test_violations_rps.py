"""rps_violations against the Robotarium's own simulator (rps): random poses and
velocities fed to a real ``rps.robotarium.Robotarium``, its ``_errors`` compared with
our counts on the same sequence.

rps's ``_validate(self, errors={})`` keeps its counts in a mutable default argument, so
they carry over between ``Robotarium`` objects of one process: every simulation runs in
a fresh subprocess that writes its poses, velocities and errors as JSON.

The velocities are written to ``r.velocities`` directly each iteration, bypassing
``set_velocities``' clamp of v and omega, so that some iterations exceed the wheel limit
(rps checks the wheel speeds of whatever ``velocities`` holds at ``step``).

Semantics (see :func:`formation_envs.metrics.rps_violations`): rps's ``actuator`` counts
iterations, as ours; its ``boundary`` counts robot-iterations and its ``collision``
pair-iterations, so they equal the sums of our iteration counts over single robots and
over pairs, and are ``>=`` our counts for the whole team.
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rps")

from formation_envs.metrics import rps_violations

RPS = {"arena": (-1.6, 1.6, -1.0, 1.0), "robot_diameter": 0.11, "wheel_radius": 0.016,
       "base_length": 0.105, "wheel_speed_limit": 0.2 / 0.016}

SIMULATE = r"""
import json, sys
import numpy as np
from rps.robotarium import Robotarium

spec = json.load(sys.stdin)
ic = np.asarray(spec["initial"], dtype=float).T.copy()          # (3, m)
vel = np.asarray(spec["velocities"], dtype=float)                # (K, m, 2)
m = ic.shape[1]
r = Robotarium(number_of_robots=m, show_figure=False, sim_in_real_time=False,
               initial_conditions=ic)
constants = {"boundaries": list(r.boundaries), "robot_diameter": r.robot_diameter,
             "wheel_radius": r.wheel_radius, "base_length": r.base_length,
             "max_wheel_velocity": r.max_wheel_velocity}
poses = []
for k in range(vel.shape[0]):
    poses.append(r.get_poses().T.copy().tolist())
    r.velocities = vel[k].T.copy()   # bypasses set_velocities' clamp
    r.step()
poses.append(r.poses.T.copy().tolist())
errors = {k: v for k, v in r._errors.items() if not k.endswith("_string")}
json.dump({"poses": poses, "errors": errors, "constants": constants}, sys.stdout)
"""


def simulate(initial: np.ndarray, velocities: np.ndarray) -> dict:
    """One Robotarium run in a fresh interpreter (rps's counts are per process)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    spec = json.dumps({"initial": initial.tolist(), "velocities": velocities.tolist()})
    proc = subprocess.run([sys.executable, "-c", SIMULATE], input=spec, capture_output=True,
                          text=True, env=env, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def _draw(rng: np.random.Generator, m: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Robots packed near the arena's top-right corner (some outside, pairs within a
    diameter), velocities on both sides of the wheel limit."""
    initial = np.column_stack([rng.uniform(1.35, 1.75, m), rng.uniform(0.75, 1.1, m),
                               rng.uniform(-np.pi, np.pi, m)])
    initial[0, 0] = rng.uniform(1.62, 1.7)  # robot 0 starts outside
    if m > 1:  # robot 1 starts within a diameter of robot 0
        a = rng.uniform(-np.pi, np.pi)
        initial[1, :2] = initial[0, :2] + 0.08 * np.array([np.cos(a), np.sin(a)])
    # wheels below 62.5 * 0.1 + 3.28 * 1 < 12.5 rad/s, robot 0's sometimes above
    velocities = np.stack([rng.uniform(-0.1, 0.1, (k, m)), rng.uniform(-1.0, 1.0, (k, m))],
                          axis=-1)
    velocities[:, 0] = np.column_stack([rng.uniform(-0.25, 0.25, k), rng.uniform(-3.0, 3.0, k)])
    return initial, velocities


@pytest.mark.parametrize("seed, m, k", [(0, 5, 60), (1, 3, 80), (2, 1, 40)])
def test_counts_match_rps(seed, m, k):
    initial, velocities = _draw(np.random.default_rng(seed), m, k)
    out = simulate(initial, velocities)
    c = out["constants"]
    assert c["boundaries"] == [-1.6, -1, 3.2, 2] and c["robot_diameter"] == RPS["robot_diameter"]
    assert (c["wheel_radius"], c["base_length"]) == (RPS["wheel_radius"], RPS["base_length"])
    assert c["max_wheel_velocity"] == RPS["wheel_speed_limit"]
    poses = np.asarray(out["poses"])                                     # (k + 1, m, 3)
    controls = np.concatenate([velocities, np.zeros((1, m, 2))])         # last row unused
    assert poses.shape == (k + 1, m, 3)
    errors = {name: out["errors"].get(name, 0) for name in ("boundary", "collision", "actuator")}
    ours = rps_violations(poses, controls, **RPS)

    # the same iteration count
    assert ours["actuator_violations"] == errors["actuator"]
    # rps: robot-iterations and pair-iterations = our counts summed over robots / pairs
    per_robot = sum(rps_violations(poses[:, [i]], controls[:, [i]], **RPS)["boundary_violations"]
                    for i in range(m))
    per_pair = sum(rps_violations(poses[:, list(p)], controls[:, list(p)], **RPS)[
        "collision_violations"] for p in itertools.combinations(range(m), 2))
    assert per_robot == errors["boundary"]
    assert per_pair == errors["collision"]
    assert ours["boundary_violations"] <= errors["boundary"]
    assert ours["collision_violations"] <= errors["collision"]
    assert (ours["boundary_violations"] > 0) == (errors["boundary"] > 0)
    assert (ours["collision_violations"] > 0) == (errors["collision"] > 0)
    if m == 1:
        assert ours["boundary_violations"] == errors["boundary"]
    # the draw exercises every check
    assert errors["actuator"] > 0 and errors["boundary"] > 0
    assert 0 < ours["actuator_violations"] < k
    if m > 1:
        assert errors["collision"] > 0


def test_counts_are_per_process():
    """Why each run has its own interpreter: two Robotaria in one process share counts."""
    code = r"""
import json, numpy as np
from rps.robotarium import Robotarium
out = []
for _ in range(2):
    r = Robotarium(number_of_robots=1, show_figure=False, sim_in_real_time=False,
                   initial_conditions=np.array([[5.0], [0.0], [0.0]]))
    for _ in range(3):
        r.get_poses(); r.step()
    out.append(r._errors["boundary"])
print(json.dumps(out))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "MPLBACKEND": "Agg"}, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == [3, 6]
