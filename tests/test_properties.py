"""Property-based tests (hypothesis): random valid scenarios and action sequences never break
the invariants; random invalid configurations always raise ValueError, never anything else."""

from __future__ import annotations

import contextlib
import math
import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formation_envs import formations as fm
from formation_envs import paths, scenarios
from formation_envs.config import Gains, ScenarioConfig
from formation_envs.coordination import DESCENT_RTOL, DESCENT_RTOL_FLOAT32
from formation_envs.envs.vector import FormationVectorEnv

#: Examples per property (raise it for a long fuzzing run: FORMATION_HYPOTHESIS_EXAMPLES=2000).
EXAMPLES = int(os.environ.get("FORMATION_HYPOTHESIS_EXAMPLES", "60"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

pos = st.floats(0.05, 3.0)


@st.composite
def path_strategy(draw):
    kind = draw(st.sampled_from(["straight", "sine", "circle", "lemniscate", "waypoints"]))
    if kind == "straight":
        return paths.StraightPath(length=draw(st.floats(1.0, 8.0)), heading=draw(st.floats(-3, 3)))
    if kind == "sine":
        return paths.SinePath(amplitude=draw(st.floats(0.0, 1.5)), wavelength=draw(st.floats(1, 8)),
                              length=draw(st.floats(1.0, 8.0)))
    if kind == "circle":
        return paths.CirclePath(radius=draw(st.floats(0.5, 4.0)), laps=draw(st.floats(0.2, 1.5)),
                                clockwise=draw(st.booleans()))
    if kind == "lemniscate":
        return paths.LemniscatePath(size=draw(st.floats(0.5, 4.0)), laps=draw(st.floats(0.2, 1.0)))
    n = draw(st.integers(2, 6))
    steps = draw(st.lists(st.tuples(st.floats(0.5, 2.0), st.floats(-1.0, 1.0)),
                          min_size=n - 1, max_size=n - 1))
    pts = np.cumsum(np.array([(0.0, 0.0), *steps]), axis=0)
    return paths.WaypointPath(waypoints=tuple(map(tuple, pts)))


@st.composite
def config_strategy(draw):
    m = draw(st.integers(1, 7))
    shapes = ["polygon", "line", "column", "wedge", "grid"] + (["square", "diamond"] if m == 4 else [])
    shape = draw(st.sampled_from(shapes))
    scale = draw(st.floats(0.3, 1.5))
    kind = draw(st.sampled_from(["rigid", "offset"]))
    leader_weight = 2.0 if m == 1 else draw(st.sampled_from([0.0, 0.5, 2.0]))
    formation = fm.preset(shape, m, scale, kind=kind, leader_weight=leader_weight)
    path = draw(path_strategy())
    dt = draw(st.floats(0.005, 0.3))
    gamma = draw(st.floats(0.3, 20.0))
    unlimited = draw(st.booleans()) and gamma * dt < 1.9
    p0, dp0 = path.evaluate(np.zeros(1), order=1)[:2]
    pts = fm.shape_points(shape, m, scale) * draw(st.floats(0.5, 1.8)) + p0[0]
    heading = math.atan2(dp0[0, 1], dp0[0, 0])
    poses = np.column_stack([pts + draw(st.floats(-0.3, 0.3)), np.full(m, heading)])
    obstacles = []
    for _ in range(draw(st.integers(0, 3))):  # on or near the path, away from the start
        s = draw(st.floats(0.35, 1.0)) * path.length
        centre = path.evaluate(np.array([s]), order=0)[0][0] + draw(st.floats(-0.5, 0.5))
        r = draw(st.floats(0.0, 0.4))
        if np.linalg.norm(poses[:, :2] - centre, axis=1).min() > r + 0.3:
            obstacles.append((*centre, r))
    return ScenarioConfig(
        name="random",
        formation=formation,
        path=path,
        initial_poses=tuple(map(tuple, poses)),
        gains=Gains(gamma=gamma, k=draw(st.floats(0.3, 10.0)), c=draw(st.floats(0.1, 5.0)),
                    alpha=draw(st.floats(0.1, 5.0)), c0=draw(st.floats(0.05, 2.0)),
                    alpha0=draw(st.floats(0.1, 5.0)), eps=draw(st.floats(0.005, 0.3))),
        dt=dt,
        substeps=draw(st.integers(1, 3)),
        precision=draw(st.sampled_from(["float64", "float64", "float32"])),
        v_max=math.inf if unlimited else draw(st.floats(0.1, 5.0)),
        omega_max=math.inf if unlimited else draw(st.floats(0.3, 10.0)),
        obstacles=tuple(obstacles),
        obstacle_activation=draw(st.floats(0.0, 1.0)),
        robot_radius=draw(st.floats(0.0, 0.1)),
        init_position_noise=draw(st.floats(0.0, 0.1)),
        init_heading_noise=draw(st.floats(0.0, 1.0)),
        max_cycles=draw(st.integers(5, 40)),
    )


@SETTINGS
@given(cfg=config_strategy(), seed=st.integers(0, 2**31), data=st.data())
def test_random_scenarios_keep_every_invariant(cfg, seed, data):
    if not (math.isfinite(cfg.v_max) and math.isfinite(cfg.omega_max)):
        cfg = scenarios.with_overrides(cfg, v_max=3.0, omega_max=6.0)  # envs need finite limits
    envs = FormationVectorEnv(cfg, num_envs=2)
    space = envs.single_observation_space
    rtol = DESCENT_RTOL if cfg.precision == "float64" else DESCENT_RTOL_FLOAT32
    obs, info = envs.reset(seed=seed)
    prev_F = info["F_refs"]
    rng = np.random.default_rng(seed)
    extreme = data.draw(st.booleans())
    for _ in range(60):
        assert all(space.contains(o) for o in obs)
        actions = rng.uniform(-1, 1, envs.action_space.shape)
        if extreme:
            actions = np.sign(actions) * rng.uniform(1, 50, actions.shape)  # out of range: clipped
        fresh = envs._autoreset.copy()
        obs, reward, term, trunc, info = envs.step(actions.astype(np.float32))
        assert np.all(np.isfinite(reward))
        for value in (info["F_refs"], info["F_robots"], info["rho"], info["leader_s"]):
            assert np.all(np.isfinite(value))
        same = ~fresh
        assert np.all(info["F_refs"][same] <= prev_F[same] + rtol * (1 + prev_F[same]))
        prev_F = info["F_refs"]


@SETTINGS
@given(cfg=config_strategy(), seed=st.integers(0, 1000))
def test_random_scenarios_expert_in_simulate_stays_finite(cfg, seed):
    from formation_envs import simulate

    traj = simulate(cfg, steps=40, seed=seed)
    for name, arr in traj.arrays().items():
        assert np.all(np.isfinite(arr)), name


NUMERIC_FIELDS = ["dt", "v_max", "omega_max", "robot_radius", "obstacle_activation",
                  "obstacle_gain", "init_position_noise", "init_heading_noise"]
BAD_VALUES = st.one_of(
    st.just(np.nan), st.just(-np.inf), st.just(-1.0), st.just("1.0"), st.just(None),
    st.just([1.0]), st.just(True), st.just({"a": 1}), st.floats(max_value=-1e-6),
)


@st.composite
def invalid_override(draw):
    choice = draw(st.integers(0, 7))
    if choice == 0:
        return {draw(st.sampled_from(NUMERIC_FIELDS)): draw(BAD_VALUES.filter(
            lambda v: not (isinstance(v, float) and v == -np.inf)))}
    if choice == 1:
        field = draw(st.sampled_from(["gamma", "k", "c", "alpha", "c0", "alpha0", "eps"]))
        value = draw(st.one_of(BAD_VALUES, st.just(0.0), st.just(np.inf)))
        return {"gains": {field: value}}
    if choice == 2:
        return {"initial_poses": draw(st.sampled_from(["M+1", "M,2", "M", "M,3,1", "()"]))}
    if choice == 3:
        return {"obstacles": draw(st.sampled_from(
            [[(1.0, 0.0)], [(1.0, 0.0, -0.1)], [(np.nan, 0.0, 0.1)], "rock", "COVER_START"]))}
    if choice == 4:
        key = draw(st.text(min_size=1, max_size=12).filter(
            lambda k: k not in ScenarioConfig.__dataclass_fields__))
        return {key: draw(st.integers())}
    if choice == 5:
        group = draw(st.sampled_from(["gains", "rewards", "observation", "path"]))
        return {group: {draw(st.text(min_size=1, max_size=8).filter(
            lambda k: k not in ("gamma", "k", "c", "alpha", "c0", "alpha0", "eps", "tracking",
                                "formation", "progress", "control", "obstacle_collision",
                                "robot_collision", "n_neighbors", "n_obstacles", "position_clip",
                                "velocity_clip", "acceleration_clip", "dtype", "amplitude",
                                "wavelength", "length", "start", "heading"))): 1.0}}
    if choice == 6:
        return {"max_cycles": draw(st.one_of(st.integers(max_value=0), st.just(2.5), st.just("10")))}
    return {"rewards": {draw(st.sampled_from(["tracking", "progress", "control"])):
                        draw(st.one_of(st.floats(max_value=-1e-9), st.just(np.nan), st.just("x")))}}


@settings(max_examples=5 * EXAMPLES, deadline=None)
@given(overrides=invalid_override(), name=st.sampled_from(scenarios.names()))
def test_invalid_configurations_always_raise_value_error(overrides, name):
    base = scenarios.get(name)
    if overrides.get("obstacles") == "COVER_START":  # an obstacle on robot 0's start
        x, y, _ = base.initial_poses[0]
        overrides = {"obstacles": [(x + 0.05, y, 0.1)]}
    if isinstance(overrides.get("initial_poses"), str):  # a shape that does not fit m
        m = base.m
        shape = {"M+1": (m + 1, 3), "M,2": (m, 2), "M": (m,), "M,3,1": (m, 3, 1), "()": ()}
        overrides = {"initial_poses": np.zeros(shape[overrides["initial_poses"]])}
    try:
        scenarios.get(name, **overrides)
    except ValueError as exc:
        # the message starts with the offending field's (dotted) name
        assert any(str(exc).startswith(key) for key in overrides), str(exc)
    else:
        raise AssertionError(f"accepted invalid overrides {overrides!r}")


@settings(max_examples=5 * EXAMPLES, deadline=None)
@given(overrides=st.dictionaries(
    st.sampled_from([*sorted(ScenarioConfig.__dataclass_fields__), "bogus"]),
    st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
              st.text(max_size=5), st.lists(st.floats(-2, 2), max_size=4),
              st.dictionaries(st.text(max_size=4), st.floats(), max_size=2)),
    max_size=3))
def test_fuzzed_overrides_raise_only_value_error(overrides):
    with contextlib.suppress(ValueError):
        scenarios.get("triangle_obstacle", **overrides)
