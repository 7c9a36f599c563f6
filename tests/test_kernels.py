"""The compiled core: user functions at both speeds, serial = parallel, the descent
safeguard's hold, callback errors, the start-up notice.

Oracles: the built-in path and formation written again by hand (as numba functions and
as vectorised numpy functions) must drive the simulator exactly as the built-ins do; the
leader under held references must move exactly as under a constant formation function
(whose references never move); a parallel run must equal the serial one bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from formation_envs import formations as fm
from formation_envs import jit, paths, scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.sim import FormationSim

# -- the triangle scenario's path and formation, written again by hand -------------------------

SINE = scenarios.get("triangle").path  # SinePath(amplitude, wavelength, start, heading)
A, K = SINE.amplitude, 2.0 * math.pi / SINE.wavelength
C, S = math.cos(SINE.heading), math.sin(SINE.heading)
X0, Y0 = SINE.start


@numba.njit
def _sine_position(s):
    x, y = s, A * math.sin(K * s)
    return X0 + C * x - S * y, Y0 + S * x + C * y


@numba.njit
def _sine_velocity(s):
    x, y = 1.0, A * K * math.cos(K * s)
    return C * x - S * y, S * x + C * y


@numba.njit
def _sine_acceleration(s):
    y = -A * K * K * math.sin(K * s)
    return -S * y, C * y


def _rotate(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.stack([X0 + C * x - S * y, Y0 + S * x + C * y], axis=1)


PY_SINE = paths.CallablePath(
    position=lambda s: _rotate(s, A * np.sin(K * s)),
    velocity=lambda s: _rotate(np.ones_like(s), A * K * np.cos(K * s)) - [X0, Y0],
    acceleration=lambda s: _rotate(np.zeros_like(s), -A * K * K * np.sin(K * s)) - [X0, Y0],
    length=SINE.length,
)
NUMBA_SINE = paths.CallablePath(_sine_position, _sine_velocity, _sine_acceleration,
                                length=SINE.length)

# Example IV.1: sum over pairs (|xi - xj|^2 - 1)^2 + sum_i (|xi|^2 - 1/3)^2
PAIRS = ((0, 1), (1, 2), (2, 0))


@numba.njit
def _tri_value(x):
    f = 0.0
    for i, j in PAIRS:
        d = (x[i, 0] - x[j, 0]) ** 2 + (x[i, 1] - x[j, 1]) ** 2 - 1.0
        f += d * d
    for i in range(3):
        q = x[i, 0] ** 2 + x[i, 1] ** 2 - 1.0 / 3.0
        f += q * q
    return f


@numba.njit
def _tri_gradient(x):
    g = np.zeros((3, 2))
    for i, j in PAIRS:
        d = (x[i, 0] - x[j, 0]) ** 2 + (x[i, 1] - x[j, 1]) ** 2 - 1.0
        for c in range(2):
            g[i, c] += 4.0 * d * (x[i, c] - x[j, c])
            g[j, c] -= 4.0 * d * (x[i, c] - x[j, c])
    for i in range(3):
        q = x[i, 0] ** 2 + x[i, 1] ** 2 - 1.0 / 3.0
        for c in range(2):
            g[i, c] += 4.0 * q * x[i, c]
    return g


@numba.njit
def _tri_hvp(x, v):
    out = np.zeros((3, 2))
    for i, j in PAIRS:
        r0, r1 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
        d0, d1 = v[i, 0] - v[j, 0], v[i, 1] - v[j, 1]
        e, e_dot = r0 * r0 + r1 * r1 - 1.0, 2.0 * (r0 * d0 + r1 * d1)
        h0, h1 = 4.0 * (e_dot * r0 + e * d0), 4.0 * (e_dot * r1 + e * d1)
        out[i, 0] += h0
        out[i, 1] += h1
        out[j, 0] -= h0
        out[j, 1] -= h1
    for i in range(3):
        q = x[i, 0] ** 2 + x[i, 1] ** 2 - 1.0 / 3.0
        q_dot = 2.0 * (x[i, 0] * v[i, 0] + x[i, 1] * v[i, 1])
        for c in range(2):
            out[i, c] += 4.0 * (q_dot * x[i, c] + q * v[i, c])
    return out


def _tri_value_np(x):
    return np.array([_tri_value(xb) for xb in x])


def _tri_gradient_np(x):
    return np.stack([_tri_gradient(xb) for xb in x])


def _config(**overrides):
    return scenarios.get("triangle", precision="float64", **overrides)


def _run(cfg, steps=120, policy="expert", seed=3):
    sim = FormationSim(cfg, num_envs=2, seed=seed)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        u = (ExpertPolicy(sim).controls(sim.observe()) if policy == "expert"
             else rng.uniform(-1, 1, (2, cfg.m, 2)) * cfg.action_scale)
        sim.step(u)
        out.append(np.concatenate([sim.pose.reshape(2, -1), sim.xt.reshape(2, -1),
                                   sim.s0[:, None]], axis=1))
    return np.array(out)


# -- user paths ---------------------------------------------------------------------------------


@pytest.mark.parametrize("path", [NUMBA_SINE, PY_SINE], ids=["numba", "python"])
def test_user_path_evaluates_like_the_builtin(path):
    s = np.linspace(-0.2, SINE.length + 0.2, 101)
    for got, want in zip(path.evaluate(s), SINE.evaluate(s), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


@pytest.mark.parametrize("path", [NUMBA_SINE, PY_SINE], ids=["numba", "python"])
def test_user_path_drives_the_simulator_like_the_builtin(path):
    want = _run(_config())
    got = _run(_config(path=path))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-11)


def test_numba_path_derivatives_match_central_differences():
    s, h = np.linspace(0.1, 3.9, 40), 1e-5
    p, dp, ddp = NUMBA_SINE.evaluate(s)
    pp, dpp, _ = NUMBA_SINE.evaluate(s + h)
    pm, dpm, _ = NUMBA_SINE.evaluate(s - h)
    np.testing.assert_allclose(dp, (pp - pm) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(ddp, (dpp - dpm) / (2 * h), atol=1e-6)


def test_mixed_or_bad_user_paths_are_refused():
    with pytest.raises(ValueError, match="all three"):
        paths.CallablePath(_sine_position, PY_SINE.velocity, _sine_acceleration)
    with pytest.raises(ValueError, match="failed"):
        paths.CallablePath(numba.njit(lambda s: (1.0 / 0.0, s)), _sine_velocity,
                           _sine_acceleration)


def test_an_error_in_a_python_path_is_raised_by_the_step():
    broken = [False]

    def position(s):
        if broken[0]:
            raise RuntimeError("user path broke")
        return PY_SINE.position(s)

    path = paths.CallablePath(position, PY_SINE.velocity, PY_SINE.acceleration,
                              length=SINE.length)
    sim = FormationSim(_config(path=path), seed=0)
    sim.step(np.zeros((1, 3, 2)))
    broken[0] = True
    with pytest.raises(RuntimeError, match="user path broke"):
        sim.step(np.zeros((1, 3, 2)))
    broken[0] = False  # the error was raised once, not kept
    sim.reset()
    sim.step(np.zeros((1, 3, 2)))


# -- user formations ----------------------------------------------------------------------------


def _user_formations():
    tri = fm.example_iv1()
    return {
        "numba_hvp": fm.CallableFormation(3, _tri_value, _tri_gradient, hvp_fn=_tri_hvp,
                                          error_unit=1.0),
        "numba_fd_hvp": fm.CallableFormation(3, _tri_value, _tri_gradient, error_unit=1.0),
        "python_fd_hvp": fm.CallableFormation(3, _tri_value_np, _tri_gradient_np, error_unit=1.0),
        "python_hvp": fm.CallableFormation(3, _tri_value_np, _tri_gradient_np,
                                           hvp_fn=tri.hvp, error_unit=1.0),
    }


FORMATION_NAMES = ["numba_hvp", "numba_fd_hvp", "python_fd_hvp", "python_hvp"]


@pytest.mark.parametrize("name", FORMATION_NAMES)
def test_user_formation_matches_example_iv1(name):
    f, tri = _user_formations()[name], fm.example_iv1()
    rng = np.random.default_rng(1)
    x, v = rng.normal(size=(5, 3, 2)), rng.normal(size=(5, 3, 2))
    for got, want in zip(f.value_and_gradient(x), tri.value_and_gradient(x), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    # the central difference of the gradient: O(h^2) ~ 1e-12 relative, plus rounding / h
    np.testing.assert_allclose(f.hvp(x, v), tri.hvp(x, v), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", FORMATION_NAMES)
def test_user_formation_drives_the_simulator_like_example_iv1(name):
    formation = _user_formations()[name]
    base = _config(rewards={"formation_scale": 0.1})
    want = _run(scenarios.with_overrides(base, formation=fm.example_iv1()))
    got = _run(scenarios.with_overrides(base, formation=formation))
    # positions and references do not depend on the Hessian; the expert's controls do, through
    # the reference acceleration (central difference: ~1e-9 relative)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 if "fd" in name else 1e-11)


def test_random_policy_with_a_numba_formation_is_exact():
    """Under a fixed action sequence nothing uses the Hessian: bit-level agreement up to the
    order of floating-point sums."""
    base = _config()
    formation = _user_formations()["numba_fd_hvp"]
    want = _run(base, policy="random")
    got = _run(scenarios.with_overrides(base, formation=formation), policy="random")
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


# -- serial and parallel kernels, precision -----------------------------------------------------


def test_parallel_kernels_equal_the_serial_ones(monkeypatch):
    cfg = scenarios.get("column_obstacles", noise={"position": 0.01, "speed": 0.05},
                        disturbance=(0.02, -0.01))
    runs = []
    for threshold in (10**9, 1):
        monkeypatch.setattr(jit, "PARALLEL_MIN_ENVS", threshold)
        sim = FormationSim(cfg, num_envs=37, seed=5)
        assert sim._parallel == (threshold == 1)
        rng = np.random.default_rng(2)
        trace = []
        for k in range(40):
            u = (ExpertPolicy(sim).controls(sim.observe()) if k % 2
                 else rng.uniform(-1, 1, (37, cfg.m, 2)) * cfg.action_scale)
            result = sim.step(u)
            if k == 20:
                sim.reset(mask=np.arange(37) % 3 == 0)
            trace += [sim.pose.copy(), sim.xt.copy(), result.reward.copy(), sim.observe()]
        runs.append(trace)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_float32_state_and_observations():
    sim = FormationSim(scenarios.get("triangle", precision="float32"), num_envs=3, seed=0)
    for _ in range(50):
        result = sim.step(ExpertPolicy(sim).controls(sim.observe()))
    assert sim.pose.dtype == sim.xt.dtype == result.reward.dtype == np.float32
    assert sim.observe(np.float32).dtype == np.float32
    ref = FormationSim(scenarios.get("triangle"), num_envs=3, seed=0)
    for _ in range(50):
        ref.step(ExpertPolicy(ref).controls(ref.observe()))
    np.testing.assert_allclose(sim.pose, ref.pose, atol=1e-4)


# -- the descent safeguard gives up: references held, the leader moves on ----------------------


def test_when_the_safeguard_gives_up_only_the_references_are_held():
    stiff = scenarios.get("octagon_circle", dt=0.5, gains={"c": 200.0})
    sim = FormationSim(stiff, seed=0)
    xt0 = sim.xt.copy()
    result = sim.step(np.zeros((1, stiff.m, 2)))
    assert result.refinements[0] == -1  # 64 times the substeps still do not descend
    np.testing.assert_array_equal(sim.xt, xt0)
    # oracle: the same leader dynamics under a formation function whose gradient vanishes
    # (references that never move), with no safeguard involved
    flat = fm.CallableFormation(stiff.m, lambda x: np.ones(x.shape[0]), np.zeros_like,
                                error_unit=1.0)
    ref = FormationSim(scenarios.with_overrides(stiff, formation=flat), seed=0)
    ref.step(np.zeros((1, stiff.m, 2)))
    assert sim.s0[0] > 0.0
    np.testing.assert_allclose(sim.s0, ref.s0, rtol=1e-14)
    np.testing.assert_allclose(sim.arc, ref.arc, rtol=1e-14)


# -- start-up notice ----------------------------------------------------------------------------


def test_a_long_compilation_prints_one_notice(monkeypatch, capsys):
    monkeypatch.setattr(jit, "NOTICE_AFTER_S", 0.05)
    with jit.compile_notice("test kernels"):
        import time

        time.sleep(0.3)
    err = capsys.readouterr().err
    assert err.count("compiling test kernels") == 1
    with jit.compile_notice("quick kernels"):
        pass
    assert "quick" not in capsys.readouterr().err


def test_a_source_change_drops_the_cached_kernels(tmp_path):
    """numba checks a cached kernel against its own module only; the package drops every
    cached kernel when any of its sources changed (kernels inline other modules)."""
    from formation_envs.jit import SOURCE_STAMP, drop_stale_cache

    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "sim.py").write_text("X = 1\n")
    (pkg / "coordination.py").write_text("Y = 1\n")
    cached = pkg / "__pycache__" / "sim.step-1.py311.nbi"
    cached.write_text("index")
    assert drop_stale_cache(str(pkg)) and not cached.exists()  # no stamp yet: dropped
    assert (pkg / "__pycache__" / SOURCE_STAMP).exists()
    cached.write_text("index")
    assert not drop_stale_cache(str(pkg)) and cached.exists()  # sources unchanged: kept
    (pkg / "coordination.py").write_text("Y = 2\n")  # another module than the kernel's
    assert drop_stale_cache(str(pkg)) and not cached.exists()
