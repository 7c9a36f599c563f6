"""Record the view-level goldens that ``tests/test_golden_views.py`` replays.

Origin: the files ``tests/data/views/<case>.npz`` were recorded from commit ``3f2e0df``
(the compiled core with ``ProceduralSim`` beside it, before issue 17's rewrite into one
simulator), checked out in a separate worktree so that uncommitted edits in the main
working tree could not leak into them::

    git worktree add /tmp/golden-views-src 3f2e0df
    PYTHONPATH=/tmp/golden-views-src python tests/data/make_golden_views.py

They pin, through the public views only (``gymnasium.make``, ``gymnasium.make_vec``,
the SB3 VecEnv and the PettingZoo ParallelEnv), what the 16 older trajectory goldens
(``make_golden.py``: float64, noise-free, one env, two policies) do not:

* float32 simulation and observations;
* the test split's start spread, measurement and actuation noise and drift, seeded;
* every reward term (the per-term infos), including the obstacle and collision terms;
* episode ends: terminated (path end, collision) and truncated, the vector env's
  ``NEXT_STEP`` autoreset and the SB3 VecEnv's same-step reset with
  ``terminal_observation`` and ``TimeLimit.truncated``;
* the residual action mode;
* ``procedural``: the drawn task parameters and the trajectories on several seeds of
  both splits, and draws inside the vector env's autoreset.

Every case stores the actions it fed (so the replay needs no random generator and no
policy), and for the expert cases the replay also checks that the expert computes
those actions from the replayed observations. Arrays per case (``T`` steps):
``obs_<k>`` (``T + 1`` observations of episode ``k``, the reset's first), ``actions_<k>``,
``rewards_<k>``, ``terminated_<k>``, ``truncated_<k>`` and ``info_<key>_<k>`` for every
numeric info key; vector views store their batch axis after the time axis; the SB3
case adds ``terminal_<k>`` (``(T, rows, D)``, NaN where a row did not end) and
``timelimit_<k>``; procedural cases store ``task_<k>`` (``TaskParams`` as JSON, per env at
every reset) and ``initial_poses_<k>`` / ``obstacles_<k>`` of the tasks drawn last.
``meta`` is a JSON string with the format tag, source commit, date, command and the
case's constructor arguments.

Regenerate only for a deliberate change of what these views return (document it in the
commit message and the docs), from a clean worktree of the committed revision as above;
the script refuses a dirty package.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import sys
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import formation_envs
from formation_envs import ExpertPolicy, env_id, parallel_env

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_golden import source_commit  # the same clean-tree check

#: Format tag stored in every file's metadata.
FORMAT = "formation-envs/golden-view/1"
OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "views")
COMMAND = "PYTHONPATH=/tmp/golden-views-src python tests/data/make_golden_views.py"
#: Seed of every case's stored random actions (an arbitrary fixed number).
ACTION_SEED = 20261221
F64 = {"precision": "float64", "observation": {"dtype": "float64"}}


@dataclass(frozen=True)
class Case:
    """One recorded run: a view of a scenario under stored or expert actions.

    Attributes:
        name: File stem.
        view: ``"gym"``, ``"vec"``, ``"sb3"`` or ``"parallel"``.
        scenario: Scenario name.
        overrides: Config overrides (``split`` included).
        policy: ``"expert"``, ``"random"`` (uniform in [-1, 1]) or ``"forward"`` (every
            robot at full speed straight ahead: into the obstacles placed on its way).
        steps: Steps per episode entry.
        seeds: Reset seed of each recorded episode (vector views: of the batch).
        num_envs: Batch size of the vector views.
        make_kwargs: Extra arguments of ``gymnasium.make_vec`` / the SB3 VecEnv.
    """

    name: str
    view: str
    scenario: str
    overrides: dict[str, Any]
    policy: str
    steps: int
    seeds: tuple[int, ...] = (0,)
    num_envs: int = 1
    make_kwargs: dict[str, Any] = field(default_factory=dict)


CASES: tuple[Case, ...] = (
    # float32: simulation and observations in single precision
    Case("gym_triangle_float32_expert", "gym", "triangle", {"precision": "float32"}, "expert", 150),
    Case("gym_triangle_obstacle_float32_random", "gym", "triangle_obstacle",
         {"precision": "float32"}, "random", 150, seeds=(1,)),
    # the test split: start spread, noise, drift (seeded); every reward term
    Case("gym_triangle_test_expert", "gym", "triangle", {"split": "test", **F64}, "expert", 150,
         seeds=(0, 7)),
    Case("gym_triangle_obstacle_test_expert", "gym", "triangle_obstacle",
         {"split": "test", **F64}, "expert", 200, seeds=(3,)),
    Case("parallel_triangle_obstacle_hit_forward", "parallel", "triangle",
         {"obstacles": ((0.35, 1.1, 0.2), (0.9, 0.6, 0.15)), "rewards": {"safety_distance": 0.3},
          **F64}, "forward", 60, seeds=(2,)),
    Case("gym_column_obstacles_test_random", "gym", "column_obstacles",
         {"split": "test", **F64}, "random", 120, seeds=(5,)),
    # episode ends: terminated at the path's end and on a collision, truncated, autoreset
    Case("vec_triangle_truncate_random", "vec", "triangle", {"max_cycles": 40, **F64}, "random",
         100, seeds=(11,), num_envs=3),
    Case("vec_triangle_path_end_expert", "vec", "triangle",
         {"path": {"length": 0.8}, "split": "test", **F64}, "expert", 120, seeds=(2,), num_envs=2),
    Case("vec_grid_nine_collision_random", "vec", "grid_nine",
         {"terminate_on_collision": True, **F64}, "random", 60, seeds=(4,), num_envs=2,
         make_kwargs={"max_episode_steps": 50}),
    Case("sb3_triangle_obstacle_random", "sb3", "triangle_obstacle",
         {"max_cycles": 30, "split": "test", **F64}, "random", 70, seeds=(9,), num_envs=2),
    Case("sb3_triangle_float32_expert", "sb3", "triangle",
         {"max_cycles": 25, "path": {"length": 1.0}}, "expert", 60, seeds=(6,), num_envs=2),
    # residual mode: a bounded correction of Algorithm III.1
    Case("gym_triangle_residual_test_random", "gym", "triangle",
         {"action_mode": "residual", "split": "test", **F64}, "random", 150, seeds=(8,)),
    Case("parallel_triangle_obstacle_residual_random", "parallel", "triangle_obstacle",
         {"action_mode": "residual", "residual_scale": 0.5, **F64}, "random", 120, seeds=(12,)),
    # procedural: drawn tasks on both splits, several seeds, draws inside autoreset
    Case("gym_procedural_train_expert", "gym", "procedural", dict(F64), "expert", 120,
         seeds=(0, 1, 2)),
    Case("gym_procedural_test_expert", "gym", "procedural", {"split": "test", **F64}, "expert",
         120, seeds=(0, 1, 2)),
    Case("parallel_procedural_test_random", "parallel", "procedural", {"split": "test", **F64},
         "random", 60, seeds=(3,)),
    Case("vec_procedural_autoreset_random", "vec", "procedural", {"max_cycles": 25, **F64},
         "random", 80, seeds=(21,), num_envs=3),
    Case("vec_procedural_float32_expert", "vec", "procedural",
         {"precision": "float32", "split": "test", "max_cycles": 40}, "expert", 90, seeds=(31,),
         num_envs=2),
    Case("sb3_procedural_random", "sb3", "procedural", {"max_cycles": 20, **F64}, "random", 45,
         seeds=(41,), num_envs=2),
)


def make_view(case: Case) -> Any:
    """The case's environment, built through the public constructors."""
    if case.view == "gym":
        return gym.make(env_id(case.scenario), **case.overrides)
    if case.view == "vec":
        return gym.make_vec(env_id(case.scenario), num_envs=case.num_envs,
                            vectorization_mode="vector_entry_point", **case.make_kwargs,
                            **case.overrides)
    if case.view == "sb3":
        from formation_envs.envs.sb3 import FormationSB3VecEnv

        return FormationSB3VecEnv(case.scenario, num_envs=case.num_envs, **case.make_kwargs,
                                  **case.overrides)
    if case.view == "parallel":
        return parallel_env(case.scenario, **case.overrides)
    raise ValueError(f"view: unknown {case.view!r}")


def simulator(env: Any) -> Any:
    """The simulator behind a view (for the procedural task read-outs)."""
    return getattr(env, "unwrapped", env).sim


def task_record(env: Any) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray]:
    """``(TaskParams of every env as dicts, initial_poses (B, m, 3), obstacles (B, K, 3))``."""
    sim = simulator(env)
    params = [dataclasses.asdict(p) for p in sim.task_params]
    # copies: the simulator's arrays are rewritten by the next reset
    return params, np.array(sim.initial_poses, dtype=np.float64), np.array(
        sim.obstacles, dtype=np.float64)


def flat_infos(view: str, info: Any, agents: list[str] | None = None) -> dict[str, np.ndarray]:
    """The numeric infos of one step as arrays (vector views: batch first; the SB3 view's
    terminal observations are handled by the caller)."""
    out: dict[str, np.ndarray] = {}
    if view == "gym":
        for k, v in info.items():
            out[k] = np.asarray(v, dtype=np.float64)
    elif view == "vec":
        for k, v in info.items():
            if not k.startswith("_"):
                out[k] = np.asarray(v, dtype=np.float64)
    elif view == "sb3":
        keys = [k for k, v in info[0].items() if np.isscalar(v) and k != "TimeLimit.truncated"]
        for k in keys:
            out[k] = np.array([row.get(k, np.nan) for row in info], dtype=np.float64)
    elif view == "parallel":
        keys = list(info[agents[0]])
        for k in keys:
            out[k] = np.array([info[a][k] for a in agents], dtype=np.float64)
    return out


def run_episode(case: Case, env: Any, seed: int, rng: np.random.Generator,
                actions_in: np.ndarray | None = None) -> dict[str, Any]:
    """Run one entry of ``case`` (recording when ``actions_in`` is None, else replaying
    those actions) and return its arrays; used by the recorder and by the replay test."""
    view = case.view
    agents = None
    if view == "sb3":
        env.seed(seed)
        obs = env.reset()
    elif view == "parallel":
        obs_d, _ = env.reset(seed=seed)
        agents = list(env.agents)
        obs = np.stack([obs_d[a] for a in agents])
    elif view == "vec":
        obs, _ = env.reset(seed=seed)
    else:
        obs, _ = env.reset(seed=seed)
    expert = ExpertPolicy(env) if case.policy == "expert" else None
    procedural = case.scenario == "procedural"
    rec: dict[str, list] = {"obs": [np.array(obs, dtype=np.float64)], "actions": [],
                            "rewards": [], "terminated": [], "truncated": []}
    infos: dict[str, list] = {}
    terminal, timelimit, tasks = [], [], []
    if procedural:
        tasks.append({"step": 0, "params": task_record(env)[0]})
    for k in range(case.steps):
        if actions_in is not None:
            action = actions_in[k]
        elif expert is not None:
            action = np.asarray(expert.predict(obs)[0], dtype=np.float64)
        elif case.policy == "forward":
            action = np.tile([1.0, 0.0], (len(agents), 1))
        else:
            shape = ((len(agents), 2) if view == "parallel" else (env.num_envs, 2)
                     if view == "sb3" else np.shape(env.action_space.sample()))
            action = rng.uniform(-1.0, 1.0, size=shape)
        if view == "parallel":
            if not env.agents:
                obs_d, _ = env.reset()
                agents = list(env.agents)
            out = env.step({a: action[i] for i, a in enumerate(agents)})
            obs_d, rew, term, trunc, info = out
            obs = np.stack([obs_d[a] for a in agents])
            reward = np.array([rew[a] for a in agents])
            terminated = np.array([term[a] for a in agents])
            truncated = np.array([trunc[a] for a in agents])
        elif view == "sb3":
            env.step_async(np.asarray(action, dtype=np.float32))
            obs, reward, dones, info = env.step_wait()
            terminated = np.array([bool(d) and not row.get("TimeLimit.truncated", False)
                                   for d, row in zip(dones, info, strict=True)])
            truncated = np.array([bool(row.get("TimeLimit.truncated", False)) for row in info])
            term_obs = np.full_like(np.asarray(obs, dtype=np.float64), np.nan)
            for r, row in enumerate(info):
                if "terminal_observation" in row:
                    term_obs[r] = row["terminal_observation"]
            terminal.append(term_obs)
            timelimit.append(truncated)
        else:
            obs, reward, terminated, truncated, info = env.step(
                np.asarray(action, dtype=np.float32 if case.overrides.get("precision") ==
                           "float32" else np.float64))
        rec["obs"].append(np.array(obs, dtype=np.float64))
        rec["actions"].append(np.asarray(action, dtype=np.float64))
        rec["rewards"].append(np.asarray(reward, dtype=np.float64))
        rec["terminated"].append(np.asarray(terminated, dtype=bool))
        rec["truncated"].append(np.asarray(truncated, dtype=bool))
        for key, value in flat_infos(view, info, agents).items():
            infos.setdefault(key, []).append(value)
        if procedural:
            ended = np.asarray(terminated) | np.asarray(truncated)
            if ended.any() and view in ("vec", "sb3"):
                # vec: the copies reset on the next step; sb3: in this step
                tasks.append({"step": k + 1, "params": task_record(env)[0]})
            if view == "gym" and ended.any():
                break
        if view in ("gym",) and (bool(np.any(terminated)) or bool(np.any(truncated))):
            break
        if view == "parallel" and not env.agents:
            break
    arrays = {key: np.array(v) for key, v in rec.items()}
    for key, v in infos.items():
        arrays[f"info_{key}"] = np.array(v)
    if view == "sb3":
        arrays["terminal"] = np.array(terminal)
        arrays["timelimit"] = np.array(timelimit)
    if procedural:
        _, poses, obstacles = task_record(env)
        arrays["initial_poses"], arrays["obstacles"] = poses, obstacles
        arrays["task"] = np.array(json.dumps(tasks, sort_keys=True))
    return arrays


def record(case: Case) -> dict[str, np.ndarray]:
    """Every episode of one case, keys suffixed ``_<k>``."""
    env = make_view(case)
    rng = np.random.default_rng(ACTION_SEED)
    out: dict[str, np.ndarray] = {}
    for k, seed in enumerate(case.seeds):
        for key, value in run_episode(case, env, seed, rng).items():
            out[f"{key}_{k}"] = value
    env.close()
    return out


def main() -> None:
    commit = source_commit()
    date = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    os.makedirs(OUT_DIR, exist_ok=True)
    total = 0
    for case in CASES:
        arrays = record(case)
        meta = {"format": FORMAT, "source_commit": commit, "date": date, "command": COMMAND,
                "case": dataclasses.asdict(case), "action_seed": ACTION_SEED,
                "numpy": np.__version__}
        path = os.path.join(OUT_DIR, f"{case.name}.npz")
        np.savez_compressed(path, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
        size = os.path.getsize(path)
        total += size
        steps = [int(arrays[f"actions_{k}"].shape[0]) for k in range(len(case.seeds))]
        ends = [(int(arrays[f"terminated_{k}"].sum()), int(arrays[f"truncated_{k}"].sum()))
                for k in range(len(case.seeds))]
        live = sorted({key[len("info_reward_"):].rsplit("_", 1)[0] for key, v in arrays.items()
                       if key.startswith("info_reward_") and np.any(v != 0)})
        print(f"{path}: steps {steps}, (terminated, truncated) {ends}, nonzero terms {live}, "
              f"{size / 1024:.1f} KiB")
    print(f"total {total / 1024:.1f} KiB from {formation_envs.__file__} at {commit}")


if __name__ == "__main__":
    main()
