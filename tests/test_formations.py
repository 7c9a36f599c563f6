"""Formation functions: analytic gradients and Hessian-vector products against finite
differences, presets, realisability checks, user-supplied F."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_envs import formations as fm


def _all_formations() -> dict[str, fm.Formation]:
    out: dict[str, fm.Formation] = {"example_iv1": fm.example_iv1()}
    for shape, m in [("polygon", 5), ("line", 4), ("column", 3), ("wedge", 5), ("grid", 7),
                     ("square", 4), ("diamond", 4)]:
        out[f"rigid_{shape}"] = fm.preset(shape, m, scale=0.8)
        out[f"offset_{shape}"] = fm.preset(shape, m, scale=0.8, kind="offset")
    out["rigid_no_leader"] = fm.preset("polygon", 4, leader_weight=0.0)
    out["stiff_octagon"] = fm.rigid_with_stiffness(fm.regular_polygon(8, 0.6))
    return out


FORMATIONS = _all_formations()


@pytest.mark.parametrize("name", sorted(FORMATIONS))
def test_gradient_matches_central_differences(name):
    f = FORMATIONS[name]
    x = np.random.default_rng(0).normal(scale=0.8, size=(6, f.m, 2))
    value, grad = f.value_and_gradient(x)
    fd = fm.finite_difference_gradient(f.value, x, h=1e-6)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd).max()))
    np.testing.assert_allclose(f.value(x), value, rtol=1e-13)
    assert np.all(value >= 0)


@pytest.mark.parametrize("name", sorted(FORMATIONS))
def test_hvp_matches_differences_of_gradient(name):
    f = FORMATIONS[name]
    rng = np.random.default_rng(1)
    x = rng.normal(scale=0.8, size=(4, f.m, 2))
    v = rng.normal(size=x.shape)
    h = 1e-6
    fd = (f.gradient(x + h * v) - f.gradient(x - h * v)) / (2 * h)
    np.testing.assert_allclose(f.hvp(x, v), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


@pytest.mark.parametrize("shape,m", [("polygon", 3), ("polygon", 6), ("line", 5), ("wedge", 7),
                                     ("grid", 9), ("square", 4), ("column", 2)])
def test_presets_vanish_on_their_shape_and_only_there(shape, m):
    pts = fm.shape_points(shape, m, 0.9)
    for kind in ("rigid", "offset"):
        f = fm.preset(shape, m, 0.9, kind=kind)
        assert f.value(pts[None])[0] == pytest.approx(0.0, abs=1e-20)
        assert np.abs(f.gradient(pts[None])).max() < 1e-12
        assert f.value(1.2 * pts[None] + 0.05)[0] > 1e-4
    # the rigid form is rotation invariant (orientation free); offsets are not
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    assert fm.preset(shape, m, 0.9).value((pts @ rot.T)[None])[0] == pytest.approx(0, abs=1e-20)
    assert fm.preset(shape, m, 0.9, kind="offset").value((pts @ rot.T)[None])[0] > 1e-3


def test_example_iv1_is_the_papers_triangle():
    f = fm.example_iv1()
    x = np.random.default_rng(2).normal(size=(5, 3, 2))
    sq = lambda v: np.sum(v * v, axis=-1)  # noqa: E731
    paper = ((sq(x[:, 0] - x[:, 1]) - 1) ** 2 + (sq(x[:, 1] - x[:, 2]) - 1) ** 2
             + (sq(x[:, 2] - x[:, 0]) - 1) ** 2 + (sq(x[:, 0]) - 1 / 3) ** 2
             + (sq(x[:, 1]) - 1 / 3) ** 2 + (sq(x[:, 2]) - 1 / 3) ** 2)
    np.testing.assert_allclose(f.value(x), paper, rtol=1e-13)
    tri = fm.regular_polygon(3, 1.0)
    assert f.value(tri[None])[0] == pytest.approx(0.0, abs=1e-28)


def test_unrealisable_triangle_is_refused():
    d = np.array([[0, 1.0, 3.0], [1.0, 0, 1.0], [3.0, 1.0, 0]])
    w = np.ones((3, 3)) - np.eye(3)
    with pytest.raises(ValueError, match="triangle inequality"):
        fm.RigidFormation(distances=d, weights=w, leader_distances=np.zeros(3),
                          leader_weights=np.zeros(3))


def test_non_planar_shape_is_refused():
    # four points at unit distance from each other form a tetrahedron, not a planar shape
    d = np.ones((4, 4)) - np.eye(4)
    with pytest.raises(ValueError, match="cannot be realised"):
        fm.RigidFormation(distances=d, weights=d, leader_distances=np.zeros(4),
                          leader_weights=np.zeros(4))


def test_leader_distances_must_be_consistent():
    tri = fm.example_iv1()
    with pytest.raises(ValueError, match="formation"):
        fm.RigidFormation(distances=tri.distances, weights=tri.weights,
                          leader_distances=(2.0, 2.0, 0.1), leader_weights=(1.0, 1.0, 1.0))


def test_asymmetric_or_negative_weights_are_refused():
    tri = fm.example_iv1()
    w = np.array(tri.weights)
    w[0, 1] = 3.0
    with pytest.raises(ValueError, match="symmetric"):
        fm.RigidFormation(distances=tri.distances, weights=w,
                          leader_distances=tri.leader_distances, leader_weights=tri.leader_weights)
    with pytest.raises(ValueError, match="leader_weights"):
        fm.RigidFormation(distances=tri.distances, weights=tri.weights,
                          leader_distances=tri.leader_distances, leader_weights=(-1.0, 1.0, 1.0))


def test_callable_formation_checks_its_gradient():
    a = np.array([[0.0, 1.0], [1.0, 0.0]])

    def value(x):
        return np.sum((x - a) ** 4, axis=(1, 2))

    def grad(x):
        return 4 * (x - a) ** 3

    f = fm.CallableFormation(m=2, value_fn=value, gradient_fn=grad)
    x = np.random.default_rng(3).normal(size=(3, 2, 2))
    np.testing.assert_allclose(f.gradient(x), grad(x))
    v = np.random.default_rng(4).normal(size=x.shape)
    np.testing.assert_allclose(f.hvp(x, v), 12 * (x - a) ** 2 * v, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="disagrees with finite differences"):
        fm.CallableFormation(m=2, value_fn=value, gradient_fn=lambda x: 3 * (x - a) ** 3)
    with pytest.raises(ValueError, match="shape"):
        fm.CallableFormation(m=2, value_fn=value, gradient_fn=lambda x: grad(x)[:, :1])
    with pytest.raises(ValueError, match="failed"):
        fm.CallableFormation(m=2, value_fn=lambda x: 1 / 0, gradient_fn=grad)


def test_stiffness_scaling_and_wedge_geometry():
    pts = fm.regular_polygon(8, 0.6)
    f = fm.rigid_with_stiffness(pts, target_stiffness=20.0)
    assert fm.stiffness(f, pts) == pytest.approx(20.0, rel=1e-9)
    w = fm.wedge(5, 1.0, math.radians(40))
    assert np.allclose(w.mean(axis=0), 0)
    with pytest.raises(ValueError, match="square"):
        fm.preset("square", 5)
    with pytest.raises(ValueError, match="formation.shape"):
        fm.preset("hexagram", 6)
