"""The bounded, scale-free reward: every term in its documented range for any policy, the
formulas of the RewardWeights table checked on constructed states, and the expert far
ahead of random, zero and lagging policies on every scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formation_envs import formations as fm
from formation_envs import paths, scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.config import Gains, RewardWeights, ScenarioConfig
from formation_envs.rewards import REWARD_TERMS, reward_terms
from formation_envs.sim import make_sim

W = RewardWeights()
#: Documented range of each term as (low, high) in units of its weight.
UNIT_RANGE = {t: (0.0, 1.0) if t == "progress" else (-1.0, 0.0) for t in REWARD_TERMS}


def test_default_bounds_are_the_sum_of_the_weights():
    low, high = W.bounds()
    assert low == pytest.approx(-sum(W.weights[t] for t in REWARD_TERMS if t != "progress"))
    assert high == W.weights["progress"]
    assert (low, high) == pytest.approx((-26.6, 1.0))  # the documented default range
    assert set(W.weights) == set(REWARD_TERMS)


def _controls(policy: str, sim, step: int, rng: np.random.Generator) -> np.ndarray:
    scale = sim.config.action_scale
    b, m = sim.num_envs, sim.m
    if policy == "expert":
        return ExpertPolicy(sim).controls(sim.observe())
    if policy == "random":
        return rng.uniform(-1, 1, (b, m, 2)) * scale
    # adversarial: saturated bang-bang, flipping every step (worst smoothness and effort)
    sign = 1.0 if step % 2 == 0 else -1.0
    return np.broadcast_to(sign * scale, (b, m, 2)).copy()


@pytest.mark.parametrize("split", ["train", "test"])
@pytest.mark.parametrize("name", scenarios.names())
def test_every_term_stays_in_its_range_for_any_policy(name, split):
    cfg = scenarios.get(name, split=split)
    low, high = cfg.rewards.bounds()
    rng = np.random.default_rng(0)
    for policy in ("expert", "random", "bang_bang"):
        sim = make_sim(cfg, num_envs=4, seed=1)
        for step in range(120):
            result = sim.step(_controls(policy, sim, step, rng))
            assert np.all(result.reward >= low - 1e-9) and np.all(result.reward <= high + 1e-9)
            for term, value in result.terms.items():
                lo, hi = UNIT_RANGE[term]
                w = cfg.rewards.weights[term]
                assert np.all(value >= lo * w - 1e-9) and np.all(value <= hi * w + 1e-9), term
            np.testing.assert_allclose(sum(result.terms.values()), result.reward, atol=1e-12)


def test_tracking_term_saturates_and_keeps_small_errors_apart():
    rho = np.array([[0.0, 0.01, 0.05, 0.5, 1e6]])
    zeros = np.zeros((1, 5, 2))
    terms = reward_terms(W, rho=rho, formation_error=np.zeros(1), progress=np.ones(1),
                         controls=zeros, previous_controls=zeros, obstacle_gap=None,
                         robot_gap=None)
    expected = -rho / (rho + W.tracking_scale)  # the table's formula, weight 1
    np.testing.assert_allclose(terms["tracking"], expected, rtol=1e-12)
    t = terms["tracking"][0]
    assert t[1] - t[2] > 0.2  # 1 cm and 5 cm differ by more than 0.2 per step
    assert t[4] > -1.0


def test_two_scale_tracking_keeps_the_near_precision_and_a_far_slope():
    """The table's two-scale formula, written out: (1 - b) S(rho/rho_s) + b S(rho/rho_f)."""
    weights = RewardWeights(tracking_far_share=0.25, tracking_far_scale=1.0)
    rho = np.array([[0.0, 0.01, 0.05, 0.5, 2.0, 1e6]])
    zeros = np.zeros((1, 6, 2))
    common = dict(formation_error=np.zeros(1), progress=np.ones(1), controls=zeros,
                  previous_controls=zeros, obstacle_gap=None, robot_gap=None)
    got = reward_terms(weights, rho=rho, **common)["tracking"][0]
    near, far = rho[0] / (rho[0] + 0.1), rho[0] / (rho[0] + 1.0)
    np.testing.assert_allclose(got, -(0.75 * near + 0.25 * far), rtol=1e-12)
    assert got.min() >= -1.0 and got.max() == 0.0
    # from 0.5 to 2 m the single-scale term costs only 0.12 more (it is nearly flat there);
    # the far share adds 0.25 * (2/3 - 1/3) = 0.083 on top of 0.75 of that
    one_scale = reward_terms(W, rho=rho, **common)["tracking"][0]
    assert one_scale[3] - one_scale[4] < 0.13
    assert got[3] - got[4] > 0.07 + 0.75 * (one_scale[3] - one_scale[4])
    # a share of 0 is the single-scale term, bit for bit
    np.testing.assert_array_equal(
        reward_terms(RewardWeights(tracking_far_scale=0.3), rho=rho, **common)["tracking"],
        reward_terms(W, rho=rho, **common)["tracking"])


def _still_sim(points: np.ndarray, formation: fm.Formation, robots: np.ndarray,
               obstacles=(), **fields):
    """A sim whose leader sits at its path's end (it no longer moves), robots at ``robots``."""
    m = len(points)
    cfg = ScenarioConfig(
        name="probe", formation=formation, path=paths.StraightPath(length=1.0),
        initial_poses=tuple((float(x), float(y), 0.0) for x, y in points - 5.0),
        gains=Gains(), obstacles=obstacles, **fields,
    )
    sim = make_sim(cfg, num_envs=1, seed=0)
    p0 = np.array([1.0, 0.0])  # StraightPath(length=1) ends at (1, 0)
    pose = np.zeros((1, m, 3))
    pose[0, :, :2] = robots + p0
    sim.set_state(pose, robots[None].copy(), np.array([1.0]))
    return sim


@pytest.mark.parametrize("points,kind", [
    (fm.regular_polygon(3, 1.0), "rigid"), (fm.regular_polygon(3, 3.0), "rigid"),
    (fm.line(4, 0.8), "rigid"), (fm.grid(3, 3, 0.7), "rigid"), (fm.square(0.8), "offset"),
])
def test_formation_term_is_scale_free(points, kind):
    # robots on the desired shape grown by formation_scale (10 %) have error 1, whatever the
    # shape, its size or the form of F: the term is then -w/2
    points = points - points.mean(axis=0)
    form = (fm.rigid_with_stiffness(points) if kind == "rigid"
            else fm.OffsetFormation(offsets=tuple(map(tuple, points))))
    sim = _still_sim(points, form, (1.0 + W.formation_scale) * points)
    result = sim.step(np.zeros((1, len(points), 2)))
    np.testing.assert_allclose(result.terms["formation"], -0.5 * W.formation, rtol=1e-9)
    sim = _still_sim(points, form, points.copy())
    result = sim.step(np.zeros((1, len(points), 2)))
    np.testing.assert_allclose(result.terms["formation"], 0.0, atol=1e-6)


@pytest.mark.parametrize("gap", [-0.02, 0.0, 0.03, 0.07, 0.1, 0.5])
def test_obstacle_margin_and_collision(gap):
    points = np.array([[0.0, 0.0], [3.0, 0.0]])
    form = fm.rigid_with_stiffness(points)
    r_obs, r_bot = 0.2, 0.05
    robots = points.copy()
    obstacle = (robots[0, 0] + 1.0 + r_obs + r_bot + gap, 0.0, r_obs)  # world frame
    sim = _still_sim(points, form, robots, obstacles=(obstacle,), robot_radius=r_bot)
    terms = sim.step(np.zeros((1, 2, 2))).terms
    expected = -W.obstacle_margin * min(1.0, max(0.0, 1.0 - gap / W.safety_distance))
    assert terms["obstacle_margin"][0, 0] == pytest.approx(expected, abs=1e-9)
    assert terms["obstacle_margin"][0, 1] == 0.0  # the other robot is far away
    assert terms["obstacle_collision"][0, 0] == (-W.obstacle_collision if gap < 0 else 0.0)


@pytest.mark.parametrize("gap", [-0.01, 0.05, 0.2])
def test_robot_margin_and_collision(gap):
    r = 0.05
    points = np.array([[0.0, 0.0], [2 * r + gap, 0.0]])
    form = fm.OffsetFormation(offsets=((0.0, 0.0), (1.0, 0.0)))
    sim = _still_sim(points, form, points.copy(), robot_radius=r)
    terms = sim.step(np.zeros((1, 2, 2))).terms
    expected = -W.robot_margin * min(1.0, max(0.0, 1.0 - gap / W.safety_distance))
    np.testing.assert_allclose(terms["robot_margin"], expected, atol=1e-9)
    np.testing.assert_array_equal(terms["robot_collision"], -W.robot_collision * (gap < 0))


def test_bang_bang_pays_the_full_smoothness_weight_and_the_expert_almost_nothing():
    cfg = scenarios.get("triangle")
    sim = make_sim(cfg, num_envs=1, seed=0)
    rng = np.random.default_rng(0)
    costs = [sim.step(_controls("bang_bang", sim, k, rng)).terms["smoothness"]
             for k in range(10)]
    np.testing.assert_allclose(costs[1:], -cfg.rewards.smoothness)  # |Δa|² / 8 = 8 / 8
    sim = make_sim(cfg, num_envs=1, seed=0)
    expert = [sim.step(ExpertPolicy(sim).controls(sim.observe())).terms for _ in range(300)]
    smooth = np.mean([t["smoothness"] for t in expert])
    control = np.mean([t["control"] for t in expert])
    assert -0.01 * cfg.rewards.smoothness < smooth <= 0.0
    assert -0.1 * cfg.rewards.control < control <= 0.0


def _returns(name: str, seed: int = 0) -> dict[str, tuple[float, int]]:
    """Per-robot mean return and episode length of four policies, run side by side."""
    policies = ("expert", "lagging", "zero", "random")
    cfg = scenarios.get(name)
    sim = make_sim(cfg, num_envs=len(policies), seed=seed)
    sim.reset(seeds=[seed] * len(policies))  # the same start for every policy
    rng = np.random.default_rng(seed)
    total = np.zeros(len(policies))
    length = np.zeros(len(policies), dtype=int)
    live = np.ones(len(policies), dtype=bool)
    while live.any():
        # Algorithm III.1 for every env, then overwritten per policy
        u = ExpertPolicy(sim).controls(sim.observe())
        u[1, :, 0] *= 0.5  # lagging: the expert at half its speed command
        u[2] = 0.0
        u[3] = rng.uniform(-1, 1, (cfg.m, 2)) * cfg.action_scale
        result = sim.step(u)
        total[live] += result.reward.mean(axis=1)[live]
        length[live] += 1
        live &= ~(result.terminated | result.truncated)
    return {p: (float(total[k]), int(length[k])) for k, p in enumerate(policies)}


@pytest.mark.parametrize("name", scenarios.names())
def test_expert_scores_far_above_random_zero_and_lagging(name):
    ret = _returns(name)
    expert, steps = ret["expert"]
    assert expert > 0.0
    for other in ("lagging", "zero", "random"):
        # at least 0.15 per step of the expert's episode ahead (measured: 0.25 to 0.42)
        assert expert - ret[other][0] > 0.15 * steps, (other, ret)
    assert not math.isclose(ret["lagging"][0], ret["zero"][0])


def test_intervention_term_is_the_filters_change_over_its_full_scale():
    """``intervention``: -w min(1, |change| / (2 sqrt 2)), so both normalised controls
    reversed in full cost the weight; 0 when no filter reports a change."""
    weights = RewardWeights(intervention=3.0)
    change = np.array([[0.0, math.sqrt(2.0), 2.0 * math.sqrt(2.0), 10.0]])
    common = dict(rho=np.zeros((1, 4)), formation_error=np.zeros(1), progress=np.zeros(1),
                  controls=np.zeros((1, 4, 2)), previous_controls=np.zeros((1, 4, 2)),
                  obstacle_gap=None, robot_gap=None)
    terms = reward_terms(weights, **common, intervention=change)
    np.testing.assert_allclose(terms["intervention"], [[0.0, -1.5, -3.0, -3.0]])
    assert not np.any(reward_terms(weights, **common)["intervention"])


def test_intervention_is_zero_without_the_filter():
    """Without ``safety="barrier"`` nothing moves the commanded controls: the term is 0
    even with a weight and controls beyond the limits."""
    cfg = scenarios.get("triangle_obstacle", rewards={"intervention": 5.0})
    sim = make_sim(cfg, num_envs=2)
    sim.reset(seeds=[0, 1])
    rng = np.random.default_rng(0)
    for _ in range(20):
        result = sim.step(rng.uniform(-3, 3, size=(2, cfg.m, 2)))
        assert not np.any(result.terms["intervention"])
