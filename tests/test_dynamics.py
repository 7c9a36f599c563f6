"""Exact unicycle integration against a fine RK4 solution of the ODE; saturation; wrapping."""

from __future__ import annotations

import numpy as np
import pytest

from formation_envs.dynamics import saturate, unicycle_rhs, unicycle_step, wrap_angle


def rk4_unicycle(pose: np.ndarray, controls: np.ndarray, dt: float, n: int = 4000) -> np.ndarray:
    h = dt / n
    p = pose.astype(float).copy()
    for _ in range(n):
        k1 = unicycle_rhs(p, controls)
        k2 = unicycle_rhs(p + 0.5 * h * k1, controls)
        k3 = unicycle_rhs(p + 0.5 * h * k2, controls)
        k4 = unicycle_rhs(p + h * k3, controls)
        p = p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return p


@pytest.mark.parametrize("omega", [2.3, -1.1, 1e-3, 1e-9, 0.0, 40.0])
def test_exact_step_matches_fine_rk4(omega):
    rng = np.random.default_rng(0)
    pose = np.column_stack([rng.normal(size=(5, 2)), rng.uniform(-np.pi, np.pi, 5)])
    controls = np.column_stack([rng.normal(size=5), np.full(5, omega)])
    dt = 0.37
    exact = unicycle_step(pose, controls, dt)
    ref = rk4_unicycle(pose, controls, dt)
    np.testing.assert_allclose(exact[:, :2], ref[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(exact[:, 2], wrap_angle(ref[:, 2]), rtol=0, atol=1e-12)


def test_straight_line_limit_loses_no_precision():
    pose = np.array([[1.0, -2.0, 0.7]])
    dt = 0.5
    straight = unicycle_step(pose, np.array([[1.5, 0.0]]), dt)
    expect = pose[0, :2] + 1.5 * dt * np.array([np.cos(0.7), np.sin(0.7)])
    np.testing.assert_array_equal(straight[0, 2], 0.7)
    np.testing.assert_allclose(straight[0, :2], expect, rtol=0, atol=2e-16)
    # a tiny turn rate deviates from the straight line by ~ v dt^2 omega / 2, no more
    tiny = unicycle_step(pose, np.array([[1.5, 1e-12]]), dt)
    assert np.abs(tiny[0, :2] - expect).max() < 1e-12


def test_full_circle_returns_to_start():
    pose = np.array([0.3, 0.4, 1.0])
    out = unicycle_step(pose, np.array([2.0, np.pi]), 2.0)  # one full turn
    np.testing.assert_allclose(out[:2], pose[:2], atol=1e-14)


def test_saturation_and_unsaturated_limits():
    u = np.array([[3.0, -9.0], [-0.5, 0.2]])
    np.testing.assert_array_equal(saturate(u, 1.0, 4.0), [[1.0, -4.0], [-0.5, 0.2]])
    np.testing.assert_array_equal(saturate(u, np.inf, np.inf), u)


def test_wrap_angle_range():
    a = np.array([np.pi, -np.pi, 3 * np.pi + 0.1, -7.0, 0.2, 1e6])
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-9)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-9)
