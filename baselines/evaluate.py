"""``python -m baselines.evaluate``: run a policy on a scenario, print and save its metrics.

Examples::

    python -m baselines.evaluate --scenario triangle --policy expert --episodes 10 \\
        --plot docs/figures/expert_triangle.png
    python -m baselines.evaluate --scenario FormationEnvs/TriangleObstacle-v1 --policy random
    python -m baselines.evaluate --policy runs/ppo_triangle --episodes 20 --out ppo.json
    python -m baselines.evaluate --set gains.gamma=10 --set dt=0.02 --save-trajectories t.npz

Every policy (one of :mod:`baselines.policies`: the expert, random, zero, a saved SB3
or RLlib model) goes through the same batched rollout loop (:mod:`baselines.rollout`) on
the same seeds: episode ``k`` is seeded ``--seed + k``. The metrics are defined in
:data:`formation_envs.metrics.METRICS_DOC` and ``docs/baselines.md``.
:func:`compare_with_expert` is the final evaluation of a training run of either framework.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from formation_envs.atomic import write_json_atomic, write_text_atomic
from formation_envs.config import SPLITS

from .cli import ArgumentParser, nonnegative_int, positive_int, run
from .overrides import make_config, parse_overrides, resolve_scenario
from .policies import NAMED_POLICIES, PolicyInfo, find_model, is_named, load_actor, policy_config
from .results import make_result, write_result
from .rollout import Rollout, run_episodes
from .runs import EVAL_DIR, Run, read_run_file
from .stats import AGGREGATED, INTERVAL_METHOD
from .tables import comparison_document, markdown_table

#: Scenario when neither ``--scenario`` nor the model's run says one.
DEFAULT_SCENARIO = "triangle"


def format_value(value: Any) -> str:
    """Numbers with 4 significant digits, ``n/a`` for null."""
    if value is None:
        return "n/a"
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


def format_table(result: Mapping[str, Any]) -> str:
    """The aggregate metrics of a result document as a text table."""
    agg = result["aggregate"]
    lines = [f"{'metric':34s} {'mean':>11s} {'std':>11s}   {'95% CI':23s} {'n':>4s}"]
    for name in AGGREGATED:
        a = agg.get(name)
        if a is None:  # a result file written before the metric existed
            a = {"mean": None, "std": None, "ci95_low": None, "ci95_high": None, "n": 0}
        ci = ("n/a" if a["ci95_low"] is None
              else f"[{format_value(a['ci95_low'])}, {format_value(a['ci95_high'])}]")
        lines.append(f"{name:34s} {format_value(a['mean']):>11s} {format_value(a['std']):>11s}"
                     f"   {ci:23s} {a['n']:>4d}")
    return "\n".join(lines)


def training_run(policy: str) -> dict[str, Any] | None:
    """The ``run.json`` of a model policy's training run, if it has one."""
    if is_named(policy):
        return None
    _, run_dir = find_model(policy)
    return read_run_file(run_dir) if run_dir else None


def evaluate(
    scenario: str,
    policy: str,
    episodes: int = 10,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    algo: str | None = None,
    deterministic: bool = True,
    batch_size: int = 256,
    split: str = "train",
) -> tuple[Rollout, dict[str, Any], PolicyInfo]:
    """Evaluate one policy: ``(rollout, result document, policy info)``.

    Args:
        scenario: Scenario name or Gymnasium ID.
        policy: ``expert``, ``random``, ``zero`` or the path of a model / run directory.
        episodes: Number of episodes (seeds ``seed ... seed + episodes - 1``).
        seed: Seed of the first episode.
        overrides: Config overrides (nested dict, as for ``scenarios.get``).
        algo: Algorithm of a model without ``run.json``.
        deterministic: Mean actions for stochastic models.
        batch_size: Episodes simulated together.
        split: ``"train"`` or ``"test"`` (the scenario's held-out conditions).

    Raises:
        ValueError: bad scenario, override, policy or count.
    """
    config = make_config(scenario, {**dict(overrides or {}), "split": split})
    actor, info = load_actor(policy, config, algo=algo, deterministic=deterministic)
    config = policy_config(config, info)  # a residual model keeps its action interface
    rollout = run_episodes(config, actor, episodes, seed=seed, batch_size=batch_size)
    return rollout, make_result(rollout, info, overrides, deterministic), info


def compare_with_expert(run: Run, cfg: Mapping[str, Any],
                        log: Callable[[str], None] = print) -> dict[str, Any] | None:
    """The final evaluation of a training run (SB3 or RLlib): its saved model and the
    expert on the same seeds, both splits; writes the comparison.

    Loads the model from the run directory exactly as ``evaluate --policy RUN_DIR`` does.
    Writes ``evaluation/model.json``, ``evaluation/expert.json`` (the training split),
    ``evaluation/model_test.json``, ``evaluation/expert_test.json`` (the held-out test
    split, same seeds), ``comparison.json`` and ``comparison.md``; returns the comparison
    document (``None`` when ``eval.episodes`` is 0).
    """
    episodes, seed = cfg["eval"]["episodes"], cfg["eval"]["seed"]
    if episodes == 0:
        return None
    results, files = [], []
    for split in SPLITS:  # the table compares on the training split
        for spec, name in (("expert", "expert"), (run.path, "model")):
            _, result, info = evaluate(cfg["scenario"], spec, episodes=episodes, seed=seed,
                                       overrides=cfg["env"], split=split)
            path = run.file(EVAL_DIR, f"{name}.json" if split == "train" else
                            f"{name}_{split}.json")
            write_result(path, result)
            log(f"{info.label} on {episodes} episodes (seeds {seed}..{seed + episodes - 1}, "
                f"{split} split):")
            log(format_table(result))
            if split == "train":
                results.append(result)
                files.append(os.path.relpath(path, run.path))
    labels = ["expert", results[1]["policy"]["label"]]
    doc = comparison_document(results, labels, files)
    write_json_atomic(run.file("comparison.json"), doc)
    title = (f"# {labels[1]} vs expert on {results[0]['scenario']}\n\n"
             f"{episodes} episodes, seeds {seed}..{seed + episodes - 1}, train split; "
             f"{INTERVAL_METHOD}.\n\n")
    write_text_atomic(run.file("comparison.md"), title + markdown_table(results, labels))
    return doc


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m baselines.evaluate",
        description="Evaluate a policy (expert, random or a trained SB3 model) on a scenario.",
    )
    parser.add_argument("--scenario", help="scenario name or Gymnasium ID (default: the model's "
                        f"training scenario, else {DEFAULT_SCENARIO})")
    parser.add_argument("--policy", default="expert",
                        help=f"{' | '.join(NAMED_POLICIES)} | PATH of a model .zip, a "
                             "checkpoint or a run directory (SB3 or RLlib)")
    parser.add_argument("--algo", help="algorithm of a model without run.json (ppo, sac, ...)")
    parser.add_argument("--episodes", type=positive_int, default=10,
                        help="number of episodes")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="seed of episode 0; episode k is seeded seed + k")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="config override, e.g. gains.gamma=5 (repeatable)")
    parser.add_argument("--split", choices=["train", "test"], default="train",
                        help="scenario split: nominal (train) or held-out test conditions")
    parser.add_argument("--out", help="write the results JSON here")
    parser.add_argument("--save-trajectories", metavar="NPZ",
                        help="write every episode's arrays (simulate()'s names) here")
    parser.add_argument("--plot", metavar="PNG", help="figure of episode 0")
    parser.add_argument("--video", metavar="GIF", help="video of episode 0 (.gif or .mp4)")
    parser.add_argument("--stochastic", action="store_true",
                        help="sample actions from a stochastic model instead of its mean")
    parser.add_argument("--batch-size", type=positive_int, default=256,
                        help="episodes simulated together")
    parser.add_argument("--quiet", action="store_true", help="print no table")
    return parser


def _main(args: argparse.Namespace) -> int:
    overrides = parse_overrides(args.overrides)
    trained = training_run(args.policy)
    scenario = resolve_scenario(args.scenario or (trained or {}).get("scenario")
                                or DEFAULT_SCENARIO)
    if trained and trained.get("overrides") and not overrides:
        print(f"note: the model was trained with overrides {trained['overrides']}; pass them "
              "with --set to evaluate it in the same configuration", file=sys.stderr)
    rollout, result, info = evaluate(
        scenario, args.policy, episodes=args.episodes, seed=args.seed, overrides=overrides,
        algo=args.algo, deterministic=not args.stochastic, batch_size=args.batch_size,
        split=args.split,
    )
    if not args.quiet:
        last = args.seed + args.episodes - 1
        print(f"{scenario} ({args.split} split) | policy {info.label} | {args.episodes} "
              f"episodes | seeds {args.seed}..{last}")
        print(format_table(result))
    written = []
    if args.out:
        write_result(args.out, result)
        written.append(args.out)
    if args.save_trajectories:
        rollout.save(args.save_trajectories, overrides, extra={"policy": info.to_json()})
        written.append(args.save_trajectories)
    if args.plot or args.video:
        from .figures import plot_episode, save_episode_video

        title = f"{scenario} ({info.label}, seed {args.seed})"
        if args.plot:
            written.append(plot_episode(rollout, 0, args.plot, title=title))
        if args.video:
            written.append(save_episode_video(rollout, 0, args.video))
    if not args.quiet:
        for path in written:
            print(f"wrote {os.fspath(path)}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit code (2 with a one-line ``error:`` for bad input)."""
    return run(_main, build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
