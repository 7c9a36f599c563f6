"""Leader paths: analytic derivatives against finite differences; waypoints; validation."""

from __future__ import annotations

import numpy as np
import pytest

from formation_envs import paths

PATHS = {
    "straight": paths.StraightPath(length=3.0, start=(1.0, -1.0), heading=0.4),
    "sine": paths.SinePath(amplitude=0.7, wavelength=3.0, length=5.0, heading=-0.3),
    "circle": paths.CirclePath(radius=1.5, center=(1.0, 2.0), laps=1.5),
    "circle_cw": paths.CirclePath(radius=2.0, clockwise=True),
    "lemniscate": paths.LemniscatePath(size=2.0, start=(1.0, 0.0), heading=0.5),
    "waypoints": paths.WaypointPath(waypoints=((0, 0), (1, 1), (2.5, 0.5), (3, -1), (5, 0))),
    "two_waypoints": paths.WaypointPath(waypoints=((0, 0), (2, 1))),
    "callable": paths.CallablePath(
        position=lambda s: np.stack([s, s**2 / 4], axis=1),
        velocity=lambda s: np.stack([np.ones_like(s), s / 2], axis=1),
        acceleration=lambda s: np.stack([np.zeros_like(s), np.full_like(s, 0.5)], axis=1),
        length=3.0,
    ),
}


@pytest.mark.parametrize("name", sorted(PATHS))
def test_derivatives_match_central_differences(name):
    path = PATHS[name]
    s = np.linspace(0.05, 0.95, 37) * path.length
    h = 1e-5
    p, dp, ddp = path.evaluate(s, order=2)
    pp, dpp, _ = path.evaluate(s + h)
    pm, dpm, _ = path.evaluate(s - h)
    scale = max(1.0, np.abs(p).max())
    np.testing.assert_allclose(dp, (pp - pm) / (2 * h), atol=1e-8 * scale)
    np.testing.assert_allclose(ddp, (dpp - dpm) / (2 * h), atol=1e-6 * scale)
    assert np.linalg.norm(dp, axis=1).min() > 0
    assert p.shape == dp.shape == ddp.shape == (s.size, 2)


def test_straight_and_circle_are_parametrised_by_arc_length():
    for path in (PATHS["straight"], PATHS["circle"]):
        dp = path.evaluate(np.linspace(0, path.length, 11), order=1)[1]
        np.testing.assert_allclose(np.linalg.norm(dp, axis=1), 1.0, rtol=1e-12)
    assert PATHS["circle"].length == pytest.approx(1.5 * 2 * np.pi * 1.5)


def test_waypoint_spline_interpolates_and_is_c2():
    path = PATHS["waypoints"]
    pts = np.array(path.waypoints)
    knots = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    np.testing.assert_allclose(path.evaluate(knots, order=0)[0], pts, atol=1e-12)
    eps = 1e-9
    for k in knots[1:-1]:
        left = path.evaluate(np.array([k - eps]))
        right = path.evaluate(np.array([k + eps]))
        for a, b in zip(left, right, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-6)
    # natural end conditions
    np.testing.assert_allclose(path.evaluate(np.array([0.0]))[2], 0.0, atol=1e-12)


def test_path_validation():
    with pytest.raises(ValueError, match="path.length"):
        paths.StraightPath(length=-1.0)
    with pytest.raises(ValueError, match="path.wavelength"):
        paths.SinePath(wavelength=0.0)
    with pytest.raises(ValueError, match="coincide"):
        paths.WaypointPath(waypoints=((0, 0), (0, 0), (1, 1)))
    with pytest.raises(ValueError, match="at least 2"):
        paths.WaypointPath(waypoints=((0, 0),))
    with pytest.raises(ValueError, match="path.waypoints"):
        paths.WaypointPath(waypoints=((0, 0), (1, np.nan)))
    with pytest.raises(ValueError, match="regular"):
        paths.CallablePath(
            position=lambda s: np.stack([s**3, 0 * s], axis=1),
            velocity=lambda s: np.stack([3 * s**2, 0 * s], axis=1),
            acceleration=lambda s: np.stack([6 * s, 0 * s], axis=1),
            length=1.0,
        )
    with pytest.raises(ValueError, match="callable"):
        paths.CallablePath(position=1, velocity=2, acceleration=3)
    with pytest.raises(ValueError, match="failed"):
        paths.CallablePath(position=lambda s: 1 / 0, velocity=lambda s: s, acceleration=lambda s: s)
