"""How far out of the training draws the 9-robot test split of ``procedural`` lies.

In a turn of curvature kappa [1/m] a robot at distance r [m] from the leader moves at
(1 + r * kappa) times the leader's speed. This prints, per team size and split, the range
of the outermost robot's r, of the path's largest curvature, and the median, 90th
percentile and largest value of their product over 200 draws (seeded, with the
generalist rows' starts of +-0.05 m). Probe script: ``python results/probes/m9_geometry.py``
(results/probes/README.md).
"""

from __future__ import annotations

import numpy as np

from baselines.overrides import make_config
from formation_envs import procedural

DRAWS = 200


def main() -> None:
    for m in (4, 9):
        for split in ("train", "test"):
            config = make_config("procedural", {"procedural": {"m": m}, "split": split,
                                                "init_position_noise": 0.05})
            rng = np.random.default_rng(3)
            radius, curvature = np.zeros(DRAWS), np.zeros(DRAWS)
            for k in range(DRAWS):
                task, params = procedural.draw_task(config, rng)
                radius[k] = np.max(task.formation.leader_distances)
                curvature[k] = params.curvature
            product = radius * curvature
            median, p90, largest = np.percentile(product, [50, 90, 100])
            print(f"m={m} {split}: r {radius.min():.2f}-{radius.max():.2f} m, "
                  f"kappa {curvature.min():.2f}-{curvature.max():.2f} 1/m, r*kappa median "
                  f"{median:.2f}, 90th percentile {p90:.2f}, largest {largest:.2f}")


if __name__ == "__main__":
    main()
