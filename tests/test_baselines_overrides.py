"""baselines.overrides: --set parsing, scenario names and Gymnasium IDs."""

from __future__ import annotations

import math

import pytest

from baselines.overrides import (
    from_json_safe,
    json_safe,
    make_config,
    merge_overrides,
    parse_overrides,
    resolve_scenario,
)


def test_dotted_keys_become_nested_dicts_with_yaml_values():
    out = parse_overrides(["gains.gamma=5", "dt=0.02", "obstacles=[[1,0,0.2]]", "gains.k=2",
                           "v_max=.inf", "terminate_on_collision=true"])
    assert out == {"gains": {"gamma": 5, "k": 2}, "dt": 0.02, "obstacles": [[1, 0, 0.2]],
                   "v_max": math.inf, "terminate_on_collision": True}
    cfg = make_config("triangle", out)
    assert cfg.gains.gamma == 5.0 and cfg.dt == 0.02 and cfg.obstacles == ((1.0, 0.0, 0.2),)


@pytest.mark.parametrize("items,match", [
    (["x"], "expected key=value"),
    (["=3"], "expected key=value"),
    (["a..b=1"], "empty key part"),
    (["dt=[1,"], "^dt: cannot parse"),
    (["gains=5", "gains.gamma=5"], "^gains: set both"),
    (["gains.gamma=5", "gains=5"], "^gains: set both"),
])
def test_bad_override_items(items, match):
    with pytest.raises(ValueError, match=match):
        parse_overrides(items)


def test_config_layer_names_the_dotted_field():
    with pytest.raises(ValueError, match=r"^gains\.foo: unknown configuration key"):
        make_config("triangle", parse_overrides(["gains.foo=1"]))
    with pytest.raises(ValueError, match=r"^dt: expected a real number"):
        make_config("triangle", parse_overrides(["dt=abc"]))


def test_scenario_names_and_gym_ids():
    assert resolve_scenario("triangle") == "triangle"
    assert resolve_scenario("FormationEnvs/TriangleObstacle-v1") == "triangle_obstacle"
    assert resolve_scenario("FormationEnvs/GridNine-v1") == "grid_nine"
    for bad in ("nope", "FormationEnvs/Triangle-v0", "Triangle-v0"):
        with pytest.raises(ValueError, match="^scenario: unknown name"):
            resolve_scenario(bad)


def test_merge_and_json_round_trip():
    merged = merge_overrides({"gains": {"gamma": 5}, "dt": 0.1}, {"gains": {"k": 3}, "dt": 0.2})
    assert merged == {"gains": {"gamma": 5, "k": 3}, "dt": 0.2}
    raw = {"v_max": math.inf, "obstacles": ((1.0, 0.0, 0.2),), "gains": {"gamma": 5}}
    safe = json_safe(raw)
    assert safe == {"v_max": ".inf", "obstacles": [[1.0, 0.0, 0.2]], "gains": {"gamma": 5}}
    assert from_json_safe(safe)["v_max"] == math.inf
