"""The RLlib tests: collected everywhere, skipped (each module ``importorskip``s ``ray.rllib``)
where the rllib extra is not installed, i.e. in the main dev venv; CI runs them in its own
venv (``.ci/run``). One local Ray instance with 2 CPUs serves the whole session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def ray_local():
    """``ray.init(num_cpus=2)`` once; ``baselines.rllib_train`` reuses a running Ray."""
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
