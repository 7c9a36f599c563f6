"""``observation.neighbor_mask``: one observation layout for every team size.

The oracle is the layout's definition (formation_envs/observations.py) written out here
with numpy: the ``k``-th real neighbour of robot ``i`` is robot ``(i + 1 + k) mod m``
(ring order) when every other robot fits the slots, else the ``n_nb`` nearest; each
offset is rotated into the robot's body frame, R(-phi_i) (x_j - x_i); the slots past the
``m - 1`` real neighbours are zero and ``neighbor_present`` is 1 exactly on the real ones.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines import export
from formation_envs import scenarios
from formation_envs.actors import ExpertPolicy
from formation_envs.config import with_overrides
from formation_envs.observations import ObservationLayout
from formation_envs.sim import FormationSim

PADDED = {"n_neighbors": 8, "neighbor_mask": True}


def _body(diff: np.ndarray, phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([diff[..., 0] * c + diff[..., 1] * s, diff[..., 1] * c - diff[..., 0] * s],
                    axis=-1)


def _expected_neighbors(pose: np.ndarray, n_slots: int) -> tuple[np.ndarray, np.ndarray]:
    """``(m, n_slots, 2)`` neighbour slots and ``(m, n_slots)`` presence, from the poses."""
    m = pose.shape[0]
    slots, present = np.zeros((m, n_slots, 2)), np.zeros((m, n_slots))
    for i in range(m):
        ring = [(i + 1 + k) % m for k in range(m - 1)]
        diff = pose[ring, :2] - pose[i, :2]
        if n_slots < m - 1:
            diff = diff[np.argsort(np.linalg.norm(diff, axis=-1), kind="stable")[:n_slots]]
        slots[i, :len(diff)] = _body(diff, pose[i, 2])
        present[i, :len(diff)] = 1.0
    return slots, present


def _states(config, steps: int = 40, seed: int = 3):
    """Observations and poses along an expert rollout (the train split, which measures
    without noise, from starts at any heading)."""
    sim = FormationSim(with_overrides(config, init_heading_noise=np.pi), seed=seed)
    policy = ExpertPolicy(sim)
    for _ in range(steps):
        obs = sim.observe()
        yield sim.pose[0].copy(), obs[0]
        sim.step(policy.controls(obs))


@pytest.mark.parametrize("name", ["triangle", "line_sine", "grid_nine"])
def test_padded_neighbour_slots_match_the_ring_order_and_the_mask(name):
    config = scenarios.get(name, observation=PADDED)
    layout = ObservationLayout.from_config(config)
    plain = ObservationLayout.from_config(scenarios.get(name))
    m = config.m
    # 8 slots of 2 and 8 flags; the rest of the layout unchanged
    assert layout.size == plain.size + 2 * (8 - min(m - 1, 8)) + 8
    for pose, obs in _states(config):
        got = layout.unpack(obs)
        slots, present = _expected_neighbors(pose, 8)
        np.testing.assert_allclose(got["neighbors"], slots, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(got["neighbor_present"], present)
        assert np.all(obs >= layout.low) and np.all(obs <= layout.high)


def test_fewer_slots_than_neighbours_are_the_nearest_all_present():
    config = scenarios.get("grid_nine", observation={"n_neighbors": 3, "neighbor_mask": True})
    layout = ObservationLayout.from_config(config)
    for pose, obs in _states(config, steps=20):
        got = layout.unpack(obs)
        slots, present = _expected_neighbors(pose, 3)
        np.testing.assert_allclose(got["neighbors"], slots, rtol=0, atol=1e-12)
        assert np.all(got["neighbor_present"] == 1.0) and present.all()


def test_without_the_mask_the_layout_has_no_flags():
    layout = ObservationLayout.from_config(scenarios.get("triangle"))
    assert layout["neighbor_present"].stop - layout["neighbor_present"].start == 0
    assert layout.unpack(np.zeros((2, layout.size)))["neighbor_present"].shape == (2, 0)


def test_one_layout_for_every_team_size():
    sizes = {scenarios.get(name, observation={**PADDED, "n_obstacles": 3}).m:
             ObservationLayout.from_config(
                 scenarios.get(name, observation={**PADDED, "n_obstacles": 3})).size
             for name in ("triangle", "line_sine", "octagon_circle", "grid_nine")}
    assert sorted(sizes) == [3, 4, 8, 9]
    assert len(set(sizes.values())) == 1


@pytest.mark.parametrize(("observation", "message"), [
    ({"n_neighbors": 5}, "neighbor_mask = True pads"),
    ({"neighbor_mask": "yes"}, "observation.neighbor_mask"),
    ({"n_neighbors": 65, "neighbor_mask": True}, "observation.n_neighbors"),
])
def test_bad_neighbour_settings_are_refused(observation, message):
    with pytest.raises(ValueError, match=message):
        scenarios.get("triangle", observation=observation)


def test_the_robotarium_export_refuses_the_mask(tmp_path, capsys):
    out = tmp_path / "experiment.py"
    code = export.main(["--policy", "expert", "--scenario", "triangle", "--format", "robotarium",
                        "--set", "observation.n_neighbors=8",
                        "--set", "observation.neighbor_mask=true", "--out", str(out)])
    assert code == 2
    assert "observation.neighbor_mask" in capsys.readouterr().err and not out.exists()


def test_under_measurement_noise_the_empty_slots_stay_empty():
    config = scenarios.get("triangle", split="test", observation=PADDED)
    layout = ObservationLayout.from_config(config)
    sim = FormationSim(config, num_envs=4, seed=5)
    policy = ExpertPolicy(sim)
    for _ in range(30):
        got = layout.unpack(sim.observe())
        assert np.all(got["neighbors"][..., 2:, :] == 0.0)
        assert np.all(np.abs(got["neighbors"][..., :2, :]).sum(-1) > 0.0)
        np.testing.assert_array_equal(got["neighbor_present"],
                                      np.broadcast_to([1.0] * 2 + [0.0] * 6, (4, 3, 8)))
        sim.step(policy.controls(sim.observe()))


def test_a_padded_run_keeps_its_layout_on_other_team_sizes(tmp_path):
    """A model trained with padded slots is evaluated with them on any scenario (the run's
    observation overrides are part of its interface, like its action mode): on a 4-robot
    scenario it gives the same episodes as an evaluation with the slots given explicitly,
    and it runs on 3 and 9 robots."""
    pytest.importorskip("stable_baselines3")
    from baselines import train
    from baselines.evaluate import evaluate

    run = tmp_path / "padded"
    slots = ["--set", "observation.n_neighbors=8", "--set", "observation.neighbor_mask=true",
             "--set", "observation.n_obstacles=3"]
    assert train.main(["--algo", "ppo", "--scenario", "line_sine", "--hp", "n_steps=32",
                       "--hp", "batch_size=64", "--n-envs", "1", "--timesteps", "128",
                       "--run-dir", str(run), "--set", "max_cycles=20", *slots,
                       "--eval-episodes", "0", "--no-progress"]) == 0
    _, plain, info = evaluate("line_sine", str(run), episodes=2, seed=3,
                              overrides={"max_cycles": 20})
    assert info.observation == {"n_neighbors": 8, "neighbor_mask": True, "n_obstacles": 3}
    assert plain["policy"]["observation"] == info.observation
    _, explicit, _ = evaluate("line_sine", str(run), episodes=2, seed=3,
                              overrides={"max_cycles": 20, "observation": info.observation})
    assert plain["per_episode"] == explicit["per_episode"]
    for name in ("triangle", "grid_nine"):
        _, result, _ = evaluate(name, str(run), episodes=1, seed=0, overrides={"max_cycles": 20})
        assert result["aggregate"]["steps"]["mean"] == 20
    # a model whose slots the scenario cannot give is refused with the reason
    from baselines.policies import PolicyInfo, policy_config
    with pytest.raises(ValueError, match="observes with"):
        policy_config(scenarios.get("triangle"),
                      PolicyInfo(spec="x", kind="model", observation={"n_neighbors": 5}))
