"""The Robotarium preset: its constants are rps's, every fixed scenario fits the arena, the
expert finishes each with no violation as rps counts them, the wheel-speed diamond holds
for any action, and the barrier certificate runs inside the step.

Oracles: the constants are copied by hand from rps 0.0.0 (``rps/robotarium_abc.py``,
``RobotariumABC.__init__``: ``time_step = 0.033``, ``robot_diameter = 0.11``,
``wheel_radius = 0.016``, ``base_length = 0.105``, ``max_linear_velocity = 0.2``,
``boundaries = [-1.6, -1, 3.2, 2]``), and tests/robotarium checks them against the
installed rps; the violation counts are checked against rps's own ``_validate`` in
tests/robotarium/test_violations_rps.py; the in-step barrier against
:func:`formation_envs.safety.unicycle_barrier`, itself checked against quadprog and rps.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import formation_envs  # noqa: F401  (registers the Gymnasium IDs)
from formation_envs import parallel_env, presets, scenarios
from formation_envs.config import with_overrides
from formation_envs.metrics import episode_metrics
from formation_envs.rollout import simulate
from formation_envs.safety import unicycle_barrier
from formation_envs.sim import make_sim

FIXED = [n for n in scenarios.names() if n != "procedural"]
RPS = {"dt": 0.033, "diameter": 0.11, "r": 0.016, "l": 0.105, "v": 0.2,
       "arena": (-1.6, 1.6, -1.0, 1.0)}


def _wheels(u: np.ndarray) -> np.ndarray:
    """rps's ``_uni_to_diff``: wheel speeds [rad/s] of controls ``(..., 2)``."""
    r, ell = RPS["r"], RPS["l"]
    return np.stack([(2 * u[..., 0] - ell * u[..., 1]) / (2 * r),
                     (2 * u[..., 0] + ell * u[..., 1]) / (2 * r)])


def test_the_preset_takes_rps_constants():
    cfg = scenarios.get("triangle", preset="robotarium")
    assert cfg.preset == "robotarium"
    assert cfg.dt == RPS["dt"] and 2 * cfg.robot_radius == pytest.approx(RPS["diameter"])
    assert cfg.v_max == RPS["v"]
    assert cfg.omega_max == pytest.approx(2 * (RPS["r"] / RPS["diameter"]) * (RPS["v"] / RPS["r"]))
    assert cfg.wheel_speed_limit == pytest.approx(RPS["v"] / RPS["r"])
    assert (cfg.wheel_radius, cfg.base_length) == (RPS["r"], RPS["l"])
    assert cfg.arena == RPS["arena"]
    assert cfg.wheel_limit == pytest.approx(0.2)
    # rps's certificate defaults (create_unicycle_barrier_certificate_with_boundary)
    assert cfg.safety == "barrier"
    assert (cfg.barrier.gain, cfg.barrier.safety_radius, cfg.barrier.projection_distance,
            cfg.barrier.magnitude_limit) == (100.0, 0.12, 0.05, 0.2)


@pytest.mark.parametrize("safety", ["barrier", "none"])
@pytest.mark.parametrize("split", ["train", "test"])
@pytest.mark.parametrize("name", FIXED)
def test_every_scenario_fits_and_the_expert_finishes_without_violations(name, split, safety):
    cfg = scenarios.get(name, split=split, preset="robotarium", safety=safety)
    x0, x1, y0, y1 = cfg.arena
    path = cfg.path.sample(400)
    assert np.all((path[:, 0] > x0) & (path[:, 0] < x1) & (path[:, 1] > y0) & (path[:, 1] < y1))
    for seed in (0, 1):
        traj = simulate(cfg, seed=seed)
        met = episode_metrics(traj.arrays(), cfg, traj.terminated_at)
        assert met["time_to_finish"] is not None, f"{name}/{split}/{seed}: did not finish"
        assert (met["boundary_violations"], met["collision_violations"],
                met["actuator_violations"]) == (0, 0, 0), f"{name}/{split}/{seed}: {met}"
        # independently of rps_violations: wheel speeds within rps's limit, bodies apart
        assert np.abs(_wheels(traj.controls[:-1])).max() <= RPS["v"] / RPS["r"]
        assert met["min_robot_separation"] > RPS["diameter"]


def test_unknown_presets_are_refused():
    with pytest.raises(ValueError, match="known: robotarium"):
        scenarios.get("triangle", preset="turtlebot")
    with pytest.raises(ValueError, match="known: robotarium"):
        scenarios.get("procedural", preset="turtlebot")
    with pytest.raises(ValueError, match="preset"):
        with_overrides(scenarios.get("triangle"), preset="robotarium")
    with pytest.raises(ValueError, match="known: robotarium"):
        presets.apply(scenarios.get("triangle"), "robotarium2")


def test_every_view_takes_the_preset():
    par = parallel_env("triangle", preset="robotarium")
    assert par.config.preset == "robotarium" and par.config.dt == RPS["dt"]
    par.close()
    env = gymnasium.make("FormationEnvs/Triangle-v1", preset="robotarium")
    assert env.unwrapped.config.preset == "robotarium"
    env.close()
    vec = gymnasium.make_vec("FormationEnvs/Triangle-v1", num_envs=2, preset="robotarium")
    assert vec.unwrapped.config.preset == "robotarium"
    vec.close()
    from formation_envs.envs.sb3 import FormationSB3VecEnv

    sb3 = FormationSB3VecEnv("triangle", num_envs=2, preset="robotarium")
    assert sb3.config.preset == "robotarium"
    sb3.close()
    # a config object plus preset= is refitted, not relabelled
    par = parallel_env(scenarios.get("triangle"), preset="robotarium")
    assert par.config.dt == RPS["dt"]
    par.close()


def test_any_action_stays_inside_the_wheel_speed_diamond():
    cfg = scenarios.get("line_sine", preset="robotarium")
    traj = simulate(cfg, policy="random", seed=3, steps=300)
    wheels = np.abs(_wheels(traj.controls[:-1]))
    assert wheels.max() <= RPS["v"] / RPS["r"]
    assert wheels.max() > 0.99 * RPS["v"] / RPS["r"]  # random actions do reach the limit
    # saturation keeps the commanded arc's curvature
    sim = make_sim(cfg, num_envs=1)
    sim.reset(seeds=[0] * 1)
    sim.step(np.tile([[0.2, 3.0]], (cfg.m, 1))[None])
    v, w = sim.controls[0, 0]
    assert w / v == pytest.approx(15.0) and abs(v) + 0.0525 * abs(w) <= 0.2


def test_arena_walls_penalise_and_can_terminate():
    cfg = scenarios.get("triangle", preset="robotarium", safety="none")
    # drive every robot straight at full speed: someone leaves the arena (the barrier,
    # on by default in the preset, would stop them at the wall)
    walled = with_overrides(cfg, terminate_outside_arena=True)
    sim = make_sim(walled, num_envs=1)
    sim.reset(seeds=[0] * 1)
    for _ in range(int(20.0 / cfg.dt)):
        result = sim.step(np.tile([[0.2, 0.0]], (cfg.m, 1))[None])
        if result.terminated[0]:
            break
    assert result.terminated[0]
    assert result.terms["obstacle_collision"][0].min() == -cfg.rewards.obstacle_collision
    x0, x1, y0, y1 = cfg.arena
    xy = sim.pose[0, :, :2]
    assert np.any((xy[:, 0] < x0) | (xy[:, 0] > x1) | (xy[:, 1] < y0) | (xy[:, 1] > y1))
    with pytest.raises(ValueError, match="terminate_outside_arena"):
        with_overrides(scenarios.get("triangle"), terminate_outside_arena=True)
    with pytest.raises(ValueError, match="arena"):
        with_overrides(cfg, arena=(1.0, -1.0, 0.0, 1.0))


def test_the_barrier_in_the_step_is_safety_unicycle_barrier():
    """safety="barrier": the step's commanded controls are unicycle_barrier's output for
    the saturated controls at the step's start, saturated again."""
    cfg = scenarios.get("grid_nine", preset="robotarium", safety="barrier")
    sim = make_sim(cfg, num_envs=3)
    sim.reset(seeds=[5] * 3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = sim.pose.copy()
        u = rng.uniform(-1, 1, size=(3, cfg.m, 2)) * [0.2, 3.6]
        sim.step(u)
        for b in range(3):
            sat = np.clip(u[b], [-0.2, -cfg.omega_max], [0.2, cfg.omega_max])
            load = np.abs(sat[:, 0]) + 0.0525 * np.abs(sat[:, 1])
            sat *= np.where(load > 0.2, 0.2 / load * (1 - 1e-9), 1.0)[:, None]
            want = unicycle_barrier(pose[b], sat, boundary=cfg.arena)
            load = np.abs(want[:, 0]) + 0.0525 * np.abs(want[:, 1])
            want *= np.where(load > 0.2, 0.2 / load * (1 - 1e-9), 1.0)[:, None]
            np.testing.assert_allclose(sim.controls[b], want, rtol=0, atol=1e-12)


def test_the_barrier_keeps_a_head_on_pair_apart():
    cfg = with_overrides(scenarios.get("triangle", preset="robotarium"),
                         initial_poses=((-0.4, 0.0, 0.0), (0.4, 0.0, math.pi), (0.0, 0.6, 0.0)),
                         init_position_noise=0.0, init_heading_noise=0.0)
    head_on = np.array([[[0.15, 0.0], [0.15, 0.0], [0.0, 0.0]]])
    gaps = {}
    for safety in ("none", "barrier"):
        sim = make_sim(with_overrides(cfg, safety=safety), num_envs=1)
        sim.reset(seeds=[0] * 1)
        gap = np.inf
        for _ in range(200):
            sim.step(head_on)
            gap = min(gap, float(np.linalg.norm(sim.pose[0, 0, :2] - sim.pose[0, 1, :2])))
        gaps[safety] = gap
    assert gaps["none"] < RPS["diameter"]  # without it they collide
    assert gaps["barrier"] > RPS["diameter"]


# -- the barrier with obstacle rows (barrier.obstacles) ---------------------------------------

OBSTACLE_BARRIER = {"safety": "barrier",
                    "barrier": {"obstacles": True, "magnitude_limit": 2.0, "obstacle_margin": 0.02,
                                "disturbance_bound": 0.01}}


@pytest.mark.parametrize("name", ["triangle_obstacle", "procedural"])
def test_the_barrier_with_obstacles_in_the_step_is_unicycle_barrier(name):
    """barrier.obstacles: the step's commanded controls are unicycle_barrier's output with
    each env's own obstacles (procedural: every env its drawn ones), the body radius plus
    the margin as clearance, the disturbance bound and no walls, saturated to the box
    again."""
    cfg = scenarios.get(name, **OBSTACLE_BARRIER, rewards={"intervention": 3.0})
    assert cfg.arena is None and cfg.wheel_limit == math.inf  # box saturation only
    sim = make_sim(cfg, num_envs=4)
    sim.reset(seeds=[3, 4, 5, 6])
    tasks = sim.tasks or [cfg] * 4
    assert any(len(t.obstacles) > 0 for t in tasks)
    rng = np.random.default_rng(1)
    limits = np.array([cfg.v_max, cfg.omega_max])
    moved = 0
    for t in range(30):  # turn rates up to 4 rad/s on odd steps: past the filter's pi clip
        pose = sim.pose.copy()
        u = rng.uniform(-1, 1, size=(4, cfg.m, 2)) * [1.0, 4.0 if t % 2 else 2.0]
        result = sim.step(u)
        for b in range(4):
            sat = np.clip(u[b], -limits, limits)
            want = unicycle_barrier(pose[b], sat, magnitude_limit=2.0,
                                    boundary=(-1e6, 1e6, -1e6, 1e6),
                                    obstacles=np.array(tasks[b].obstacles).reshape(-1, 3),
                                    obstacle_clearance=cfg.robot_radius + 0.02,
                                    disturbance_bound=0.01)
            want = np.clip(want, -limits, limits)
            np.testing.assert_allclose(sim.controls[b], want, rtol=0, atol=1e-12)
            # the intervention term: -w min(1, |(u_cmd - u_safe) / limits| / (2 sqrt 2))
            change = np.linalg.norm((sat - want) / limits, axis=1)
            np.testing.assert_allclose(result.terms["intervention"][b],
                                       -3.0 * np.minimum(change / (2 * math.sqrt(2)), 1.0),
                                       rtol=0, atol=1e-9)
            moved += int(np.sum(change > 1e-6))
    assert moved > 0  # the certificate acted, so the term was checked off zero


@pytest.mark.parametrize("name", ["triangle_obstacle", "column_obstacles"])
def test_the_barrier_keeps_the_robots_off_the_obstacles(name):
    """The expert without its avoidance term drives through the obstacles; with the
    obstacle rows its robots keep the margin and still finish the path."""
    free = with_overrides(scenarios.get(name), obstacle_gain=0.0)
    out = {}
    for label, cfg in (("none", free), ("barrier", with_overrides(free, **OBSTACLE_BARRIER))):
        tr = simulate(cfg, "expert", seed=0)
        out[label] = (float(tr.clearance.min()),
                      episode_metrics(tr.arrays(), cfg, tr.terminated_at))
    assert out["none"][0] < 0.0 and out["none"][1]["obstacle_collisions"] > 0
    clearance, barrier = out["barrier"]
    assert clearance >= 0.02 - 1e-3
    assert barrier["obstacle_collisions"] == 0 and barrier["time_to_finish"] is not None


# -- procedural under the preset: every draw fits the arena ----------------------------------


def _inside(points: np.ndarray, arena, margin: float) -> bool:
    x0, x1, y0, y1 = arena
    return bool(np.all((points[:, 0] >= x0 + margin) & (points[:, 0] <= x1 - margin)
                       & (points[:, 1] >= y0 + margin) & (points[:, 1] <= y1 - margin)))


@pytest.mark.parametrize("split", ["train", "test"])
def test_procedural_draws_fit_the_arena(split):
    """Every drawn task, rebuilt through the public classes (``sim.tasks``), lies in the
    arena with the preset's margin: the path's samples with the formation's disc around
    them, the starts after the worst noise, the obstacles; and the table rows are the
    rebuilt task's (a batch-1 simulator of it runs as env b does)."""
    cfg = scenarios.get("procedural", split=split, preset="robotarium")
    assert cfg.preset == "robotarium" and cfg.dt == RPS["dt"] and cfg.arena == RPS["arena"]
    assert cfg.procedural.unit == pytest.approx(presets.PROCEDURAL_SCALE)
    margin = cfg.procedural.arena_margin
    sim = make_sim(cfg, num_envs=6)
    sim.reset(seeds=list(range(6)))
    tol = 1e-9
    for task in sim.tasks:
        assert task.arena == RPS["arena"] and task.procedural is None
        slots = np.asarray(task.formation.leader_distances).max() + task.robot_radius
        path = task.path.sample(2049)
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):  # the disc's extreme points
            assert _inside(path + slots * np.array([sx, sy]), cfg.arena, margin - tol - 0.01)
        starts = np.asarray(task.initial_poses)[:, :2]
        worst = task.robot_radius + math.sqrt(2.0) * task.init_position_noise
        for sx, sy in ((1, 1), (-1, -1), (1, -1), (-1, 1)):
            assert _inside(starts + worst * np.array([sx, sy]), cfg.arena, margin - tol)
        obs = np.asarray(task.obstacles).reshape(-1, 3)
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            assert _inside(obs[:, :2] + obs[:, 2:] * np.array([sx, sy]), cfg.arena,
                           margin - tol)
    # the rebuilt task runs exactly as its env (the rows are the classes' kernel arguments;
    # no start noise, which each simulator would draw from its own generator's state)
    quiet = scenarios.get("procedural", preset="robotarium", init_position_noise=0.0,
                          init_heading_noise=0.0)
    sim = make_sim(quiet, num_envs=3)
    sim.reset(seeds=[7, 8, 9])
    one = make_sim(sim.tasks[2], num_envs=1)
    one.reset(seeds=[0])
    np.testing.assert_array_equal(one.pose[0], sim.pose[2])
    u = np.tile([0.1, 0.3], (3, cfg.m, 1))
    for _ in range(20):
        sim.step(u)
        one.step(u[2:3])
    np.testing.assert_allclose(one.pose[0], sim.pose[2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(one.s0[0], sim.s0[2], rtol=0, atol=1e-12)


@pytest.mark.parametrize("split", ["train", "test"])
def test_procedural_expert_finishes_without_violations(split):
    """The expert finishes seeded draws of both splits with no rps violation (the preset's
    barrier on); benchmarks/procedural_expert.py --preset robotarium runs more."""
    cfg = scenarios.get("procedural", split=split, preset="robotarium")
    for seed in (0, 1, 2):
        traj = simulate(cfg, seed=seed)
        met = episode_metrics(traj.arrays(), traj.config, traj.terminated_at)
        assert met["time_to_finish"] is not None, f"{split}/{seed}: did not finish"
        assert (met["boundary_violations"], met["collision_violations"],
                met["actuator_violations"]) == (0, 0, 0), f"{split}/{seed}: {met}"
        assert np.abs(_wheels(traj.controls[:-1])).max() <= RPS["v"] / RPS["r"]


def test_procedural_spec_unit_scales_the_draw():
    """Oracle: a spec whose every length is scaled by k (its ranges, its unit, and the
    config's robot radius, start noise and obstacle activation) draws the paper-scale
    task of the same seed scaled by k, and its formation's weights by 1/k^2 (so grad F
    scales like the positions). Without an arena nothing is moved."""
    k = 0.6
    base = scenarios.get("procedural")
    spec = base.procedural

    def scaled(r):
        return {"spacing": (k * r.spacing[0], k * r.spacing[1]),
                "curvature": (r.curvature[0] / k, r.curvature[1] / k),
                "obstacle_radius": (k * r.obstacle_radius[0], k * r.obstacle_radius[1])}

    small = scenarios.get(
        "procedural", procedural={"unit": k, "path_length": (k * spec.path_length[0],
                                                             k * spec.path_length[1]),
                                  "train": scaled(spec.train), "test": scaled(spec.test)},
        robot_radius=k * base.robot_radius, init_position_noise=k * base.init_position_noise,
        obstacle_activation=k * base.obstacle_activation,
        observation={"max_obstacle_radius": k * spec.radius_bound})
    from formation_envs.procedural import draw_task

    same = 0
    for seed in range(12):
        a, pa = draw_task(base, np.random.default_rng(seed))
        b, pb = draw_task(small, np.random.default_rng(seed))
        if (pa.rejections, pa.path_kind, pa.shape) != (pb.rejections, pb.path_kind, pb.shape):
            continue  # a decision at a rounding edge (rare)
        same += 1
        s = np.linspace(0.0, 1.0, 50)
        np.testing.assert_allclose(b.path.evaluate(s * b.path.length, order=0)[0],
                                   k * a.path.evaluate(s * a.path.length, order=0)[0],
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.asarray(b.initial_poses)[:, :2],
                                   k * np.asarray(a.initial_poses)[:, :2], atol=1e-9)
        np.testing.assert_allclose(np.asarray(b.obstacles).reshape(-1, 3),
                                   k * np.asarray(a.obstacles).reshape(-1, 3), atol=1e-9)
        np.testing.assert_allclose(b.formation.distances, k * np.asarray(a.formation.distances),
                                   atol=1e-9)
        np.testing.assert_allclose(b.formation.weights,
                                   np.asarray(a.formation.weights) / k**2, rtol=1e-9)
    assert same >= 10


def test_procedural_preset_refits_the_spec_and_applies_overrides_on_top():
    cfg = scenarios.get("procedural", preset="robotarium", procedural={"m": 3},
                        max_cycles=500)
    assert cfg.m == 3 and cfg.max_cycles == 500
    assert cfg.procedural.train.spacing == pytest.approx((0.3, 0.45))
    assert cfg.procedural.path_length == presets.PROCEDURAL_PATH_LENGTH
    with pytest.raises(ValueError, match="formation"):
        scenarios.get("procedural", preset="robotarium", formation=scenarios.get("triangle")
                      .formation)
    # the same preset through a view's preset= argument
    par = parallel_env(scenarios.get("procedural"), preset="robotarium")
    assert par.config.procedural.unit == pytest.approx(presets.PROCEDURAL_SCALE)
    par.close()


@pytest.mark.parametrize("name", ["triangle", "triangle_obstacle", "line_sine"])
def test_the_rewards_length_scales_follow_the_similarity(name):
    """Every length scale of the reward (both tracking scales, the safety distance) is
    multiplied by the similarity's k, read here off the geometry: the ratio of the
    distances between the first two starts. (Overrides given with the preset apply on top,
    in the arena's units, so the defaults are what is scaled.)"""
    base = scenarios.get(name)
    pre = scenarios.get(name, preset="robotarium")
    a, b = np.asarray(base.initial_poses)[:2, :2], np.asarray(pre.initial_poses)[:2, :2]
    k = np.linalg.norm(b[1] - b[0]) / np.linalg.norm(a[1] - a[0])
    assert 0.0 < k < 1.0
    for field in ("tracking_scale", "tracking_far_scale", "safety_distance"):
        assert getattr(pre.rewards, field) == pytest.approx(k * getattr(base.rewards, field),
                                                            rel=1e-9), field
    assert pre.rewards.tracking_far_share == base.rewards.tracking_far_share  # not a length
