"""BenchMARL (examples/benchmarl_mappo.py): MAPPO and IPPO train for a few iterations on a
formation task through BenchMARL's custom-task mechanism.

BenchMARL pins ``torchrl<0.12`` and is not in the dev extra: these tests run where it is
installed (``pip install -e ".[benchmarl]"`` in its own venv, see docs/clients.md) and skip
elsewhere.

Oracles: BenchMARL's own counters (iterations, frames) against the requested budget, and
its own logs against the documented reward contract: the batch mean of the reward equals
the sum of the batch means of the ``reward_<term>`` infos (a sum of terms, by linearity),
one logged series per term in ``formation_envs.rewards.REWARD_TERMS``.
"""

from __future__ import annotations

import csv
import importlib.util
import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("benchmarl")

from formation_envs.rewards import REWARD_TERMS

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "benchmarl_mappo.py"


def _example():
    spec = importlib.util.spec_from_file_location("benchmarl_mappo", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # BenchMARL pickles the task config: its class must import
    spec.loader.exec_module(mod)
    return mod


def _series(folder: Path, name: str) -> list[float]:
    (path,) = folder.glob(f"*/scalars/{name}.csv")
    with path.open() as f:
        return [float(row[1]) for row in csv.reader(f)]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_benchmarl_trains_a_few_iterations_and_logs_every_reward_term(algo, tmp_path):
    ex = _example()
    iters, frames, scenario = 2, 120, "triangle_obstacle"
    exp = ex.make_experiment(algo, scenario, iters=iters, frames_per_batch=frames, n_envs=2,
                             max_cycles=30, seed=0, save_folder=tmp_path)
    exp.run()
    assert exp.n_iters_performed == iters and exp.total_frames == iters * frames

    group = "robot"
    assert list(exp.group_map) == [group] and len(exp.group_map[group]) == 3
    out = Path(exp.folder_name)
    reward_mean = _series(out, "collection_reward_reward_mean")
    terms = {t: _series(out, f"collection_{group}_info_reward_{t}") for t in REWARD_TERMS}
    assert len(reward_mean) == iters
    for k in range(iters):
        total = sum(v[k] for v in terms.values())
        assert math.isfinite(total)
        assert total == pytest.approx(reward_mean[k], rel=1e-5, abs=1e-6)
    assert all(math.isfinite(x) for x in _series(out, f"train_{group}_loss_objective"))


def test_unknown_algorithm_is_refused():
    with pytest.raises(ValueError, match="algo: must be one of"):
        _example().make_experiment("qmix")
