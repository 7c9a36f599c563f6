"""formation_envs.safety.unicycle_barrier against the Robotarium's own certificate, rps's
``create_unicycle_barrier_certificate_with_boundary()`` at its defaults (the same as ours).

Skipped where rps (PyPI ``robotarium-python-simulator``) or cvxopt is not installed, i.e.
in the main dev venv. Run in a venv that has them, with the package on the path::

    PYTHONPATH=. python -m pytest -q tests/robotarium/test_barrier_rps.py -p no:cacheprovider

On 120 random states (tests/barrier_states.py: m = 2..9, points near each other and near
the walls):

* **rps's own settings** (cvxopt with ``reltol = feastol = 1e-2``, ``maxiters = 50``, set by
  rps on import): cvxopt stops at a relative duality gap of 1e-2. The objective
  ``|u - d|^2`` has Hessian ``2 I``, so a feasible ``u`` with gap ``g`` lies within
  ``sqrt(g)`` of the optimum, and ``|f*| <= |d|^2`` (``u = 0`` is feasible), so the points'
  velocities may differ by about ``sqrt(1e-2) |d| = 0.1 |d|`` (plus cvxopt's 1e-2
  feasibility slack). Measured (2026-12-21, cvxopt 1.3.3): the SI-velocity difference is at
  most 0.47 of that bound; per robot, ``max(|dv| / 0.2 m/s, l |domega| / 0.2 m/s)`` is at
  most 0.068 (|dv| <= 0.0137 m/s, |domega| <= 0.239 rad/s), median over states 0.008. The
  test asserts the bound and the normalised difference <= 0.15 (about twice the measured
  maximum).
* **cvxopt tightened** (``reltol = abstol = feastol = 1e-10``, ``maxiters = 200``; rps's
  global settings restored afterwards): measured |dv| <= 7.5e-9 m/s, |domega| <= 3.9e-7
  rad/s; the test asserts both <= 1e-6.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

pytest.importorskip("cvxopt")
barrier_certificates = pytest.importorskip("rps.utilities.barrier_certificates")

from cvxopt.solvers import options  # noqa: E402

from formation_envs.safety import unicycle_barrier  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from barrier_states import ELL, LIMIT, random_states, rps_qp  # noqa: E402

STATES = random_states(seed=20261222, count=120)


def _differences():
    """Per state: ``(ours - rps)`` controls ``(m, 2)`` and rps's clamped SI input ``d``."""
    cert = barrier_certificates.create_unicycle_barrier_certificate_with_boundary()
    out = []
    for pose, controls in STATES:
        ours = unicycle_barrier(pose, controls)
        # rps clamps its inputs in place and takes (2, N) / (3, N): give it copies.
        theirs = np.asarray(cert(controls.T.copy(), pose.T.copy())).T
        out.append((pose, ours - theirs, rps_qp(pose, controls)[2]))
    return out


def test_rps_at_its_own_loose_settings():
    assert options["reltol"] == 1e-2 and options["feastol"] == 1e-2  # rps's settings
    worst = 0.0
    for pose, diff, d in _differences():
        normalised = np.maximum(np.abs(diff[:, 0]), ELL * np.abs(diff[:, 1])) / LIMIT
        worst = max(worst, normalised.max())
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        si = np.column_stack([c * diff[:, 0] - ELL * s * diff[:, 1],
                              s * diff[:, 0] + ELL * c * diff[:, 1]])
        assert np.linalg.norm(si) <= np.sqrt(1e-2) * np.linalg.norm(d) + 1e-9
    assert worst <= 0.15, worst


def test_rps_with_cvxopt_tightened():
    saved = dict(options)
    try:
        options.update(reltol=1e-10, abstol=1e-10, feastol=1e-10, maxiters=200)
        diffs = _differences()
    finally:
        options.clear()
        options.update(saved)
    worst_v = max(np.abs(diff[:, 0]).max() for _, diff, _ in diffs)
    worst_omega = max(np.abs(diff[:, 1]).max() for _, diff, _ in diffs)
    assert worst_v <= 1e-6, worst_v
    assert worst_omega <= 1e-6, worst_omega
