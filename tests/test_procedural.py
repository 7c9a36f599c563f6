"""The ``procedural`` scenario: validation, fixed shapes, seeding across views, the test
split's disjointness, the expert's solvability, and reset by mask."""

from __future__ import annotations

import copy
import dataclasses
import math
import os

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formation_envs as fe
from formation_envs import formations, paths, scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.config import UnknownConfigKeyError, with_overrides
from formation_envs.envs.vector import FormationVectorEnv
from formation_envs.jit import PARALLEL_MIN_ENVS
from formation_envs.procedural import (
    NO_CURVATURE,
    TRACK_MARGIN,
    ProceduralSpec,
    _c_hypot,
    _geometry,
    _near_track,
    _tracks,
    draw_task,
    max_curvature,
    path_geometry,
)
from formation_envs.rollout import record_episodes
from formation_envs.sim import FormationSim, make_sim, pack

EXAMPLES = int(os.environ.get("FORMATION_HYPOTHESIS_EXAMPLES", "60"))
ID = "FormationEnvs/Procedural-v1"


# ------------------------------------------------------------------------------------------
# Validation
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("procedural", "match"), [
    ({"m": 1}, r"procedural\.m: expected an integer >= 2, got 1"),
    ({"m": 2.5}, r"procedural\.m: expected an integer"),
    ({"max_obstacles": 4}, r"procedural\.max_obstacles: expected an integer in \[0, 3\]"),
    ({"max_obstacles": -1}, r"procedural\.max_obstacles"),
    ({"path_length": (7.0, 4.0)}, r"procedural\.path_length: expected \(low, high\)"),
    ({"path_length": (0.1, 4.0)}, r"procedural\.path_length: .*1 <= low"),
    ({"jitter": 0.5}, r"procedural\.jitter: must lie in \[0, 0\.1\]"),
    ({"train": {"spacing": (0.8, 0.5)}}, r"procedural\.train\.spacing: expected \(low, high\)"),
    ({"train": {"spacing": (0.1, 0.5)}}, r"procedural\.train\.spacing: .*0\.2 <= low"),
    ({"test": {"obstacle_radius": (0.2, 0.2, 0.3)}}, r"procedural\.test\.obstacle_radius: "
                                                     r"expected shape \(2\)"),
    ({"test": {"spacing": (0.7, 1.0)}}, r"procedural\.test\.spacing: must not overlap"),
    ({"test": {"curvature": (0.3, 0.6)}}, r"procedural\.test\.curvature: must not overlap"),
    ({"train": {"curvature": (0.0, float("nan"))}}, r"procedural\.train\.curvature"),
    ({"path_kinds": ["helix"]}, r"procedural\.path_kinds: must be one of"),
    ({"path_kinds": []}, r"procedural\.path_kinds: expected a non-empty list"),
    ({"path_kinds": ["sine", "sine"]}, r"procedural\.path_kinds: names must not repeat"),
    ({"path_kinds": ["straight"]}, r"procedural\.path_kinds: a straight path has curvature 0"),
    ({"shapes": ["square"]}, r"procedural\.shapes: must be one of"),
    ({"max_tries": 0}, r"procedural\.max_tries"),
    ({"blocking_obstacles": 1.5}, r"procedural\.blocking_obstacles: must lie in \[0, 1\]"),
    ({"blocking_obstacles": "half"}, r"procedural\.blocking_obstacles: expected a real number"),
    ({"mm": 3}, r"procedural\.mm: unknown configuration key"),
    ({"train": {"size": (1, 2)}}, r"procedural\.train\.size: unknown configuration key"),
])
def test_bad_spec_raises_value_error_naming_the_field(procedural, match):
    with pytest.raises(ValueError, match=match):
        scenarios.get("procedural", procedural=procedural)


def test_unknown_keys_are_also_type_errors_and_specs_validate_directly():
    with pytest.raises(UnknownConfigKeyError):
        scenarios.get("procedural", procedural={"robots": 3})
    with pytest.raises(ValueError, match=r"procedural\.m"):
        ProceduralSpec(m=0)
    with pytest.raises(ValueError, match="split: must be one of"):
        scenarios.get("procedural", split="validation")
    with pytest.raises(ValueError, match="procedural: expected a ProceduralSpec or a dict"):
        scenarios.get("procedural", procedural=4)


@pytest.mark.parametrize("field", ["formation", "path", "initial_poses", "obstacles"])
def test_drawn_fields_cannot_be_overridden(field):
    with pytest.raises(ValueError, match=rf"^{field}: the procedural scenario draws it"):
        scenarios.get("procedural", **{field: None})


def test_simulator_refuses_templates_it_cannot_keep_fixed_shapes_for():
    cfg = scenarios.get("procedural")
    with pytest.raises(ValueError, match=r"observation\.n_obstacles: the procedural scenario"):
        FormationSim(with_overrides(cfg, observation={"n_obstacles": None}))
    with pytest.raises(ValueError, match=r"observation\.max_obstacle_radius: must be >="):
        FormationSim(with_overrides(cfg, observation={"max_obstacle_radius": 0.1}))
    with pytest.raises(ValueError, match=r"procedural\.m: 6 differs from the config's m = 4"):
        FormationSim(with_overrides(cfg, procedural={"m": 6}))
    with pytest.raises(ValueError, match="num_envs"):
        FormationSim(cfg, num_envs=0)


def test_generator_gives_up_with_a_clear_error():
    # a start spread no draw can keep collision-free: every draw is rejected
    cfg = scenarios.get("procedural", init_position_noise=3.0, procedural={"max_tries": 5})
    with pytest.raises(ValueError, match=r"procedural: no task passed the rejection rules in 5 "
                                         r"draws \(last: robots start"):
        make_sim(cfg, seed=0)


# ------------------------------------------------------------------------------------------
# The scenario and its shapes
# ------------------------------------------------------------------------------------------


def test_procedural_is_the_last_scenario_with_a_gymnasium_id():
    assert scenarios.names()[-1] == "procedural"
    assert fe.env_id("procedural") == ID and ID in gym.registry
    assert scenarios.get("procedural").m == 4
    assert scenarios.get("procedural").procedural == ProceduralSpec()


def test_observation_shapes_are_fixed_across_draws_and_splits():
    spaces = {}
    for split in ("train", "test"):
        env = fe.parallel_env("procedural", split=split)
        space = env.observation_space("robot_0")
        spaces[split] = (space.shape, space.low.tolist(), space.high.tolist(),
                         env.state_space.shape)
        counts = set()
        for seed in range(40):
            obs, _ = env.reset(seed=seed)
            k = len(env.sim.tasks[0].obstacles)
            counts.add(k)
            state = env.state()
            assert env.state_space.contains(state)
            for o in obs.values():
                assert o.shape == space.shape and space.contains(o)
                present = env.layout.unpack(o)["obstacle_present"]
                assert present.shape == (3,) and present.sum() == k
        assert counts == {0, 1, 2, 3}  # the shapes stayed fixed while the task changed
    assert spaces["train"] == spaces["test"]  # a policy trained on one runs on the other


@pytest.mark.parametrize("m", [2, 6])
def test_any_number_of_robots(m):
    cfg = scenarios.get("procedural", procedural={"m": m})
    assert cfg.m == m and cfg.procedural.m == m
    env = fe.parallel_env("procedural", procedural={"m": m})
    obs, _ = env.reset(seed=3)
    assert len(obs) == m
    assert env.layout.unpack(obs["robot_0"])["neighbors"].shape == (m - 1, 2)
    sim = make_sim(cfg, num_envs=3, seed=0)
    assert all(t.m == m for t in sim.tasks)
    sim.step(ExpertPolicy(sim).controls(sim.observe()))
    assert sim.pose.shape == (3, m, 3)


def test_tasks_are_ordinary_configs_in_the_rows_of_one_simulator():
    sim = make_sim(scenarios.get("procedural"), num_envs=4, seed=11)
    assert type(sim) is FormationSim
    assert len({(t.path, t.formation) for t in sim.tasks}) == 4  # four different tasks
    for b, task in enumerate(sim.tasks):
        assert task.procedural is None and task.name == "procedural"
        assert sim.path_length[b] == task.path.length
        k = len(task.obstacles)
        np.testing.assert_array_equal(sim.obstacles[b, :k], np.reshape(task.obstacles, (k, 3)))
        assert not sim.obstacles[b, k:].any()  # padding


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_a_batch_of_different_tasks_equals_each_task_alone(precision):
    """Oracle: env b of a heterogeneous batch (one kernel call for all) follows exactly the
    trajectory of a batch-1 simulator of its drawn task, a fixed scenario."""
    cfg = scenarios.get("procedural", precision=precision)
    sim = make_sim(cfg, num_envs=5, seed=3)
    singles = [FormationSim(task, num_envs=1, seed=0) for task in sim.tasks]
    for b, single in enumerate(singles):
        single.set_state(sim.pose[b:b + 1], sim.xt[b:b + 1], sim.s0[b:b + 1])
    sim.set_state(sim.pose.copy(), sim.xt.copy(), sim.s0.copy())
    expert = ExpertPolicy(cfg)
    for _ in range(60):
        u = expert.controls(sim.observe())
        result = sim.step(u)
        for b, single in enumerate(singles):
            alone = single.step(u[b:b + 1])
            np.testing.assert_array_equal(sim.pose[b], single.pose[0])
            np.testing.assert_array_equal(sim.xt[b], single.xt[0])
            np.testing.assert_array_equal(result.reward[b], alone.reward[0])
            np.testing.assert_array_equal(sim.observe()[b], single.observe()[0])


PATH_CLASSES = {"straight": paths.StraightPath, "sine": paths.SinePath, "arc": paths.CirclePath,
                "lemniscate": paths.LemniscatePath, "waypoints": paths.WaypointPath}


@pytest.mark.parametrize("split", ["train", "test"])
def test_compiled_draws_equal_their_tasks_rebuilt_through_the_public_classes(split):
    """The compiled draw of a batch (one parallel call; env b seeded b, 256 seeds) against
    an independent reference per env: its config's path and formation rebuilt field by
    field through their public classes pack (sim.pack) to exactly the record and table
    rows the kernel wrote; that path's own geometry gives the TaskParams' length and
    curvature; the read-outs are the config's; and the same seed drawn alone (draw_task,
    the serial kernel) gives the same task and parameters."""
    cfg = scenarios.get("procedural", split=split)
    spec, ranges = cfg.procedural, cfg.procedural.ranges(split)
    n = max(256, PARALLEL_MIN_ENVS)
    sim = make_sim(cfg, num_envs=n, seed=0)
    assert sim._parallel  # the batch is drawn by the parallel kernel
    record, floats, ints = sim._tables.args()
    kinds = set()
    for b in range(n):
        task, params = sim.tasks[b], sim.task_params[b]
        path = type(task.path)(**{f.name: getattr(task.path, f.name)
                                  for f in dataclasses.fields(task.path) if f.init})
        form = task.formation
        formation = formations.RigidFormation(form.distances, form.weights,
                                              form.leader_distances, form.leader_weights)
        rebuilt = dataclasses.replace(task, path=path, formation=formation)
        unit = max(formation.scaled_value(cfg.rewards.formation_scale), 1e-12)
        rec, row_f, row_i = pack(rebuilt, sim.layout, unit)
        assert record[b] == rec[0], f"env {b}: record"
        np.testing.assert_array_equal(floats[b, :row_f.size], row_f)
        np.testing.assert_array_equal(ints[b, :row_i.size], row_i)
        assert not floats[b, row_f.size:].any() and not ints[b, row_i.size:].any()
        # what was drawn, measured on the rebuilt task
        _, cum, kappa = path_geometry(path)
        assert isinstance(path, PATH_CLASSES[params.path_kind]) and params.split == split
        assert params.path_length == cum[-1] and params.curvature == kappa.max()
        assert ranges.curvature[0] <= params.curvature <= ranges.curvature[1]
        assert params.obstacle_radii == tuple(r for _, _, r in task.obstacles)
        assert params.shape in spec.shapes and params.rejections >= 0
        assert ranges.spacing[0] <= params.spacing <= ranges.spacing[1]
        assert 0.0 <= params.jitter <= spec.jitter
        np.testing.assert_array_equal(sim.initial_poses[b], np.asarray(task.initial_poses))
        k = len(task.obstacles)
        np.testing.assert_array_equal(sim.obstacles[b, :k], np.reshape(task.obstacles, (k, 3)))
        assert sim.path_length[b] == path.length and sim.formation_unit[b] == unit
        np.testing.assert_array_equal(sim._start_leader[b], path.evaluate(np.zeros(1))[0][0])
        # the same seed alone
        alone, alone_params = draw_task(cfg, np.random.default_rng(b))
        assert alone == task and alone_params == params
        kinds.add(params.path_kind)
    # every kind the split accepts (the test split's range refuses every lemniscate drawn)
    assert kinds == ({"straight", "sine", "arc", "lemniscate", "waypoints"} if split == "train"
                     else {"sine", "arc", "waypoints"})


# ------------------------------------------------------------------------------------------
# The draw's geometry against numpy (what it reproduces), and its shortcuts
# ------------------------------------------------------------------------------------------

_GEOMETRY_PATHS = [
    paths.StraightPath(length=5.3, start=(0.2, -0.4), heading=0.7),
    paths.StraightPath(length=4.0, heading=0.0),  # speed exactly 1
    paths.SinePath(amplitude=0.9, wavelength=3.1, length=6.0, start=(1.0, 2.0), heading=-2.0),
    paths.CirclePath(radius=1.7, center=(0.5, 0.5), laps=0.6, start_angle=0.3, clockwise=True),
    paths.LemniscatePath(size=2.5, laps=0.45, start=(-1.0, 0.0), heading=0.4),
    paths.WaypointPath(waypoints=((0.0, 0.0), (1.0, 0.8), (2.1, -0.7), (3.0, 0.9), (4.2, 0.0))),
    paths.WaypointPath(waypoints=((0.0, 0.0), (2.0, 1.0), (4.0, 0.0))),
]


@pytest.mark.parametrize("path", _GEOMETRY_PATHS, ids=lambda p: type(p).__name__)
def test_draw_geometry_is_numpy_s_on_the_path_s_own_evaluation(path):
    """The draw's compiled pass (a spline's segment walked as s grows, the C library's
    hypot inlined, a straight path's speed computed once) gives, bit for bit, what numpy
    computes from the path's public evaluation (a binary search per sample for a spline):
    linspace samples, np.hypot speeds, a sequential trapezoid cumsum; the curvature
    ``|p' x p''| / |p'|^3`` to rounding (numpy's ``** 3`` is not correctly rounded)."""
    s, cum, kappa = path_geometry(path)
    want_s = np.linspace(0.0, path.length, s.size)
    np.testing.assert_array_equal(s, want_s)
    _, d1, d2 = path.evaluate(want_s)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    want_cum = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(want_s))])
    np.testing.assert_array_equal(cum, want_cum)
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    np.testing.assert_allclose(kappa, cross / speed**3, rtol=1e-14, atol=0.0)
    # the length-only pass (its own loop): the same lengths, stopped after the first sample
    # beyond the limit
    limit = 0.6 * want_cum[-1]
    kind, pf, pi = path.kernel_args
    s2, cum2 = np.empty(s.size), np.empty(s.size)
    top, slowest, done = _geometry(kind, pf, pi, float(path.length), s2, cum2, np.empty(0),
                                   np.empty(((s.size + 7) // 8, 2)), np.empty(6),
                                   NO_CURVATURE, limit)
    assert done == int(np.argmax(want_cum > limit)) + 1 and top == 0.0
    np.testing.assert_array_equal(cum2[:done], want_cum[:done])
    assert slowest == speed[:done].min()


def test_inlined_hypot_is_the_c_library_s():
    """``_c_hypot`` (glibc 2.35's algorithm, inlined into the draw) against the C library's
    ``hypot`` that numpy calls, on 2 million random pairs across 18 magnitudes and the
    special values; the fallback covers what the fast path leaves out."""
    import platform

    libc, version = platform.libc_ver()
    if libc != "glibc" or tuple(map(int, version.split(".")[:2])) < (2, 35):
        pytest.skip(f"the draw inlines glibc 2.35's hypot; this C library is {libc} {version}")
    rng = np.random.default_rng(7)
    scales = 10.0 ** rng.integers(-310, 308, size=(2_000_000, 2))
    pairs = rng.uniform(-1, 1, (2_000_000, 2)) * np.where(rng.random((2_000_000, 1)) < 0.5,
                                                            1.0, scales)
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 2.0**511, 2.0**-459,
                        2.0**-54, 1.0, 3.0])
    grid = np.stack(np.meshgrid(special, special), -1).reshape(-1, 2)
    pairs = np.concatenate([pairs, grid])
    got, want = _hypot_all(pairs), np.hypot(pairs[:, 0], pairs[:, 1])
    assert np.array_equal(got, want, equal_nan=True)
    assert _c_hypot(3.0, -4.0) == 5.0  # and through the dispatcher


def _hypot_all(pairs: np.ndarray) -> np.ndarray:
    import numba

    @numba.njit
    def run(p):
        out = np.empty(p.shape[0])
        for i in range(p.shape[0]):
            out[i] = _c_hypot(p[i, 0], p[i, 1])
        return out

    return run(pairs)


def test_near_track_skips_only_blocks_too_far_to_matter():
    """``_near_track`` skips a block of track points by its path point alone; on random
    formations, paths and obstacles (many within rounding of the limit) its answer is the
    brute-force one over every point."""
    rng = np.random.default_rng(3)
    checked = near = 0
    for _ in range(60):
        m = int(rng.integers(2, 7))
        slots = rng.uniform(-1.2, 1.2, (m, 2))
        centres = np.cumsum(rng.uniform(-0.2, 0.3, (int(rng.integers(5, 60)), 2)), axis=0)
        tracks = np.empty((5 * m * len(centres) + 5 * m, 2))
        n = _tracks(centres, slots, tracks[5 * m:], tracks[:5 * m])
        points = tracks[5 * m:5 * m + n]
        reach = float(np.sqrt((slots**2).sum(1)).max())
        for _ in range(40):
            c = centres[rng.integers(len(centres))] + rng.uniform(-3, 3, 2)
            r, limit = rng.uniform(0.05, 0.5), rng.choice([0.0, rng.uniform(0, 0.6)])
            gap = math.sqrt(((points - c) ** 2).sum(1).min()) - r
            if rng.random() < 0.3:  # put the obstacle at the limit, to rounding
                limit = gap
            want = gap < limit
            got = _near_track(points, 5 * m, centres, reach, rng.uniform(0, len(centres)),
                              c[0], c[1], r, limit)
            assert got == want, (m, c, r, limit, gap)
            checked, near = checked + 1, near + want
    assert checked == 2400 and 200 < near < 2200


# ------------------------------------------------------------------------------------------
# Seeding: the same seed gives the same task and episode in every view
# ------------------------------------------------------------------------------------------


def _actions(seed, steps, m):
    return np.random.default_rng(seed).uniform(-1, 1, size=(steps, m, 2)).astype(np.float32)


@pytest.mark.parametrize("split", ["train", "test"])
def test_same_seed_same_task_and_episode_in_every_view(split):
    seed, steps = 21, 12
    par = fe.parallel_env("procedural", split=split)
    genv = gym.make(ID, split=split)
    venv = FormationVectorEnv("procedural", num_envs=3, split=split)
    par.reset(seed=seed + 1)
    genv.reset(seed=seed + 1)
    venv.reset(seed=seed)  # copy i is seeded seed + i
    task = par.sim.tasks[0]
    assert genv.unwrapped.sim.tasks[0] == task
    assert venv.sim.tasks[1] == task
    assert venv.sim.tasks[0] != task and venv.sim.tasks[2] != task
    acts = _actions(5, steps, 4)
    for a in acts:
        obs_p = par.step(dict(zip(par.possible_agents, a, strict=True)))[0]
        obs_g = genv.step(a.reshape(-1))[0]
        obs_v = venv.step(np.stack([a, a, a]).reshape(3, -1))[0]
        joint = np.concatenate([obs_p[agent] for agent in par.possible_agents])
        np.testing.assert_array_equal(obs_g, joint)
        np.testing.assert_array_equal(obs_v[1], joint)


def test_vector_env_autoreset_matches_sync_vector_env():
    # new tasks at every autoreset, with the test split's noise: as SyncVectorEnv over
    # single envs (Gymnasium's reference implementation of NEXT_STEP autoreset)
    from formation_envs.envs.gym_env import FormationGymEnv

    kw = {"split": "test", "max_cycles": 5}
    venv = FormationVectorEnv("procedural", num_envs=2, **kw)
    sync = gym.vector.SyncVectorEnv([lambda: FormationGymEnv("procedural", **kw)] * 2)
    obs_v, _ = venv.reset(seed=3)
    obs_s, _ = sync.reset(seed=3)
    np.testing.assert_array_equal(obs_v, obs_s)
    first = list(venv.sim.tasks)
    for a in np.random.default_rng(0).uniform(-1, 1, (14, *venv.action_space.shape)):
        obs_v, rew_v, _, trunc_v, _ = venv.step(a.astype(np.float32))
        obs_s, rew_s, _, trunc_s, _ = sync.step(a.astype(np.float32))
        np.testing.assert_array_equal(obs_v, obs_s)
        np.testing.assert_allclose(rew_v, rew_s, rtol=1e-6)
        np.testing.assert_array_equal(trunc_v, trunc_s)
    assert venv.sim.tasks[0] != first[0]  # episodes ended and new tasks were drawn
    assert [e.unwrapped.sim.tasks[0] for e in sync.envs] == venv.sim.tasks


def test_sb3_vecenv_draws_the_same_tasks():
    pytest.importorskip("stable_baselines3")
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    sb3 = FormationSB3VecEnv("procedural", num_envs=2, seed=40)
    sb3.reset()
    single = make_sim(scenarios.get("procedural"), seed=40 + 4)  # copy 1: seed + 1 * m
    assert sb3.sim.tasks[1] == single.tasks[0]


def test_sb3_checkers_and_a_short_ppo_run():
    pytest.importorskip("stable_baselines3")
    import warnings

    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    from stable_baselines3.common.vec_env import VecMonitor

    from formation_envs.envs.sb3 import FormationSB3VecEnv

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(gym.make(ID).unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []
    venv = VecMonitor(FormationSB3VecEnv("procedural", num_envs=2, max_cycles=40))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=300)  # episodes end and reset (new tasks) inside step_wait
    assert model.num_timesteps >= 256


def test_a_batch_equals_single_simulators_seeded_alike():
    cfg = scenarios.get("procedural", split="test")  # with noise and drift
    batch = make_sim(cfg, num_envs=3, seed=5)
    singles = [make_sim(cfg, num_envs=1, seed=5 + i) for i in range(3)]
    for _ in range(30):
        u = ExpertPolicy(batch).controls(batch.observe())
        batch.step(u)
        for i, s in enumerate(singles):
            s.step(u[i:i + 1])
    for i, s in enumerate(singles):
        assert s.tasks[0] == batch.tasks[i]
        np.testing.assert_array_equal(s.pose[0], batch.pose[i])
        np.testing.assert_array_equal(s.observe()[0], batch.observe()[i])


def test_reset_by_mask_draws_only_those_envs():
    sim = make_sim(scenarios.get("procedural"), num_envs=4, seed=0)
    for _ in range(5):
        sim.step(ExpertPolicy(sim).controls(sim.observe()))
    before = list(sim.tasks)
    pose = sim.pose.copy()
    steps = sim.steps.copy()
    sim.reset(mask=np.array([False, True, False, True]))
    assert sim.tasks[0] is before[0] and sim.tasks[2] is before[2]
    assert sim.tasks[1] != before[1] and sim.tasks[3] != before[3]
    np.testing.assert_array_equal(sim.pose[[0, 2]], pose[[0, 2]])
    np.testing.assert_array_equal(sim.steps, [steps[0], 0, steps[2], 0])
    # the redrawn env continues its generator: what a single sim draws at its second reset
    single = make_sim(scenarios.get("procedural"), num_envs=1, seed=1)
    for _ in range(5):
        single.step(ExpertPolicy(single).controls(single.observe()))
    single.reset()
    assert single.tasks[0] == sim.tasks[1]


def test_set_state_and_copies_of_a_procedural_simulator():
    sim = make_sim(scenarios.get("procedural"), num_envs=2, seed=2)
    pose = sim.pose.copy()
    pose[0, :, 2] = 1.0
    sim.set_state(pose, pose[..., :2] - sim.leader_xy[:, None], np.zeros(2))
    np.testing.assert_allclose(sim.pose[0, :, 2], 1.0)
    assert np.all(sim.metrics()["rho"] < 1e-12)
    with pytest.raises(ValueError, match=r"pose: expected a finite array of shape \(2, 4, 3\)"):
        sim.set_state(pose[:1], pose[:1, :, :2], np.zeros(1))
    with pytest.raises(ValueError, match=r"s0: must lie in \[0, L\]"):
        sim.set_state(pose, sim.xt, sim.path_length + 1.0)
    twin = copy.deepcopy(sim)  # a copy steps alike and shares nothing (PettingZoo's seed test)
    twin.step(ExpertPolicy(twin).controls(twin.observe()))
    sim.step(ExpertPolicy(sim).controls(sim.observe()))
    np.testing.assert_array_equal(twin.pose, sim.pose)
    assert not np.shares_memory(twin.pose, sim.pose)


def test_metrics_have_clearance_for_every_env():
    sim = make_sim(scenarios.get("procedural"), num_envs=12, seed=0)
    met = sim.metrics()
    counts = np.array([len(t.obstacles) for t in sim.tasks])
    assert (counts == 0).any() and (counts > 0).any()
    assert met["clearance"].shape == (12, 4)
    assert np.all(np.isinf(met["clearance"][counts == 0]))
    assert np.all(np.isfinite(met["clearance"][counts > 0]))
    assert sim.derived.geometry.obstacle_clearance.shape == (12, 4, 3)
    no_obstacles = make_sim(scenarios.get("procedural", procedural={"max_obstacles": 0}), seed=0)
    assert "clearance" not in no_obstacles.metrics() and no_obstacles.obstacles.shape == (1, 0, 3)


def test_simulate_records_the_drawn_task():
    traj = fe.simulate("procedural", seed=3, steps=5)
    task = make_sim(scenarios.get("procedural"), seed=3).tasks[0]
    assert traj.config == task
    np.testing.assert_array_equal(traj.obstacles, np.asarray(task.obstacles).reshape(-1, 3))


def test_frames_keep_their_size_across_tasks():
    pytest.importorskip("pygame")
    env = fe.parallel_env("procedural", render_mode="rgb_array")
    shapes = set()
    for seed in range(3):
        env.reset(seed=seed)
        shapes.add(env.render().shape)
    assert len(shapes) == 1


# ------------------------------------------------------------------------------------------
# The test split draws what the train split never does
# ------------------------------------------------------------------------------------------


def _measured(task):
    """Quantities read off a drawn task itself (not from the generator's records)."""
    d = np.asarray(task.formation.distances)
    nearest = d[np.triu_indices(task.m, 1)].min()
    radii = [r for _, _, r in task.obstacles]
    return nearest, max_curvature(task.path), radii


@settings(max_examples=EXAMPLES, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), split=st.sampled_from(["train", "test"]))
def test_splits_are_disjoint(seed, split):
    template = scenarios.get("procedural", split=split)
    spec = template.procedural
    task, params = draw_task(template, np.random.default_rng(seed))
    own, other = spec.ranges(split), spec.ranges("test" if split == "train" else "train")
    # every point moves at most jitter * spacing per axis: a pair's distance changes by at
    # most 2 sqrt(2) jitter * spacing, and every shape's nearest pair is `spacing` apart
    slack = 2.0 * math.sqrt(2.0) * spec.jitter
    nearest, kappa, radii = _measured(task)
    assert own.spacing[0] * (1 - slack) <= nearest <= own.spacing[1] * (1 + slack)
    assert not other.spacing[0] * (1 - slack) <= nearest <= other.spacing[1] * (1 + slack)
    assert own.curvature[0] <= kappa <= own.curvature[1]
    assert not other.curvature[0] <= kappa <= other.curvature[1]
    for r in radii:
        assert own.obstacle_radius[0] <= r <= own.obstacle_radius[1]
        assert not other.obstacle_radius[0] <= r <= other.obstacle_radius[1]
    assert own.spacing[0] <= params.spacing <= own.spacing[1]
    assert task.split == split and len(task.obstacles) <= spec.max_obstacles
    if split == "test":
        assert task.init_heading_noise == math.pi and task.noise.position > 0
        assert task.disturbance != (0.0, 0.0) and params.path_kind != "straight"


# ------------------------------------------------------------------------------------------
# The expert solves the draws
# ------------------------------------------------------------------------------------------


class _Expert:
    """Algorithm III.1 for the rollout loop (its ``controls``, or ``fn(sim, obs, active)``)."""

    def __init__(self, config):
        self._policy = ExpertPolicy(config)

    def controls(self, observations):
        return self._policy.controls(observations)

    def __call__(self, sim, observations, active):
        return self.controls(observations)


def _expert_outcomes(split, seeds):
    cfg = scenarios.get("procedural", split=split)
    rec = record_episodes(cfg, _Expert(cfg), seeds)
    clear = np.nanmin(rec.arrays["clearance"], axis=(1, 2))
    gap = np.nanmin(rec.arrays["separation"], axis=(1, 2)) - 2 * cfg.robot_radius
    return rec, clear, gap


@pytest.mark.parametrize("split", ["train", "test"])
def test_expert_solves_the_draws(split):
    seeds = list(range(1000, 1012))
    rec, clear, gap = _expert_outcomes(split, seeds)
    assert np.all(rec.terminated_at >= 0), "the leader did not reach the end of its path"
    assert np.all(clear > 0.0), f"obstacle collision: clearances {clear}"
    assert np.all(gap > 0.0), f"robot collision: gaps {gap}"
    assert any(len(t.obstacles) for t in rec.tasks)


@pytest.mark.slow
@pytest.mark.parametrize("split", ["train", "test"])
def test_expert_solves_500_draws(split):
    for start in range(0, 500, 100):
        rec, clear, gap = _expert_outcomes(split, list(range(start, start + 100)))
        bad = np.flatnonzero((rec.terminated_at < 0) | (clear <= 0) | (gap <= 0))
        assert bad.size == 0, f"seeds {[start + int(k) for k in bad]} not solved"


# ------------------------------------------------------------------------------------------
# Obstacles across the reference tracks (procedural.blocking_obstacles)
# ------------------------------------------------------------------------------------------


def _blocking(split: str, share: float):
    return scenarios.get("procedural", split=split, procedural={"blocking_obstacles": share})


@pytest.mark.parametrize("split", ["train", "test"])
def test_blocking_obstacles_meet_some_robot_s_circle_round_the_path(split):
    """Every obstacle drawn with share 1 lies across a track: then, whatever the formation's
    orientation (a rigid formation's is free), some robot's distance d_i from the leader
    puts the circle of radius d_i round some point of the path through the obstacle's disc:
    ``| |p(s) - c| - d_i | < r``. A necessary condition, checked on the task's own path
    (densely sampled) and its formation's leader distances, not on the draw's tracks."""
    template = _blocking(split, 1.0)
    n_obstacles = 0
    for seed in range(12):
        task, _ = draw_task(template, np.random.default_rng(seed))
        p = task.path.sample(4097)
        d_leader = np.asarray(task.formation.leader_distances)
        for cx, cy, r in task.obstacles:
            n_obstacles += 1
            dist = np.hypot(p[:, 0] - cx, p[:, 1] - cy)
            miss = np.abs(dist[:, None] - d_leader[None, :]).min()
            assert miss < r, f"seed {seed}: obstacle ({cx:.2f}, {cy:.2f}, {r:.2f}) off every track"
    assert n_obstacles >= 10


def _reference_clearances(config, seeds):
    """Per obstacle of every episode: the smallest distance [m] between any robot's reference
    (as the simulator moves it, Algorithm III.1 driving the robots) and its surface."""
    rec = record_episodes(config, _Expert(config), seeds)
    out = []
    for k, task in enumerate(rec.tasks):
        refs = rec.arrays["refs"][k]
        refs = refs[np.isfinite(refs[..., 0]).all(axis=1)]
        for cx, cy, r in task.obstacles:
            out.append(np.hypot(refs[..., 0] - cx, refs[..., 1] - cy).min() - r)
    return np.array(out)


def test_blocking_obstacles_block_the_references_the_simulator_moves():
    """With share 1 the references the simulator gives the robots run into (or within the
    track margin of) nearly every obstacle; with the default share 0 they keep clear of
    nearly every one (the draw checks five turns of the formation, the simulator turns it
    as F's descent does)."""
    seeds = list(range(2000, 2024))
    limit = _blocking("train", 0.0).robot_radius + TRACK_MARGIN
    blocked = _reference_clearances(_blocking("train", 1.0), seeds)
    clear = _reference_clearances(_blocking("train", 0.0), seeds)
    assert blocked.size >= 15 and clear.size >= 15
    # measured at these seeds: 22 of 22 within the limit (20 run through the obstacle) with
    # share 1, 0 of 26 with share 0
    assert np.mean(blocked < limit) >= 0.9, np.round(blocked, 3)
    assert np.mean(clear < limit) <= 0.05, np.round(clear, 3)
