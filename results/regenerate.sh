#!/usr/bin/env bash
# Regenerate results/: every training run, then the comparisons (see results/README.md).
#
#   bash results/regenerate.sh train [SCENARIO [ROW]]  # the 66 runs, two at a time (one core
#                                      # each), at most 1041 run-minutes, ~8.7 hours on 2 cores
#                                      # (the rows with a step count end early); SCENARIO/ROW:
#                                      # only those
#   bash results/regenerate.sh rllib     # the RLlib PPO run (run it with the rllib venv active)
#   bash results/regenerate.sh compare   # the comparison tables and plots, both splits (in the
#                                        # rllib venv where triangle/rllib_ppo_s0 exists)
#   bash results/regenerate.sh robotarium  # the run on the Robotarium preset, then its table
#   bash results/regenerate.sh generalist  # the generalist tables: every scenario, both splits
#
# Every run uses a shipped config (baselines/configs/ppo.yaml, ppo_robust.yaml, rllib/ppo.yaml) with no
# expert data and the default reward (the generalist rows: tracking_scale 1.0); the command-line settings are the scenario, the seed,
# the wall-time budget, action_mode=residual for the residual rows, $PLAIN for the rows
# trained with ppo.yaml's earlier plain-Gaussian hyperparameters, and the settings named
# below for the other rows ($FAST, $GENERALIST, $MIX, $NOISE, $ANNEAL, the jitter).
# Runs write into $OUT (default results/); checkpoints/ and tb/ are deleted afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-results}
JOBS=${JOBS:-2}
EPISODES=20
SEED=1000

# The hyperparameters of ppo.yaml before gSDE (a plain Gaussian, mean clipped to the box):
# the ppo_plain rows, and the residual and procedural rows, were trained with them.
PLAIN="--hp use_sde=false --hp sde_sample_freq=-1 --hp policy_kwargs.log_std_init=-0.5 \
--hp policy_kwargs.squash_output=false --hp policy_kwargs.ortho_init=true"

# Issue 18's throughput settings (256 scenario copies per batch, 64-step rollouts, 4096
# minibatches, 4 epochs) on ppo.yaml's gSDE policy: the ppo_fast rows.
FAST="--n-envs 256 --hp n_steps=64 --hp batch_size=4096 --hp n_epochs=4"

# The generalist rows: one layout for every team size (8 neighbour slots with the mask, 3
# obstacle slots) and the tracking term's scale at 1 m (issue 18, item 6), on procedural.
GENERALIST="--set init_position_noise=0.05 --set rewards.tracking_scale=1.0 \
--set observation.n_neighbors=8 --set observation.neighbor_mask=true \
--set observation.n_obstacles=3"

# The generalist over every team size: the same, with one VecEnv per size from 3 to 9 robots
# (3 scenario copies each, 126 rows) in one batch.
MIX="-o team_sizes=[3,4,5,6,7,8,9] --n-envs 3"

# The barrier certificate with obstacle rows (docs/method.md §17), its point-speed clamp above
# the scenarios' speeds: the generalist_shield rows train (and are evaluated) through it.
SHIELD="--set safety=barrier --set barrier.obstacles=true --set barrier.magnitude_limit=2.5"

# The test split's sensor and actuation noise (the scenarios' TEST_CONDITIONS), in training:
# the ppo_noise rows.
NOISE="--set noise.position=0.01 --set noise.heading=0.02 --set noise.speed=0.02 \
--set noise.turn_rate=0.05"

# The learning rate annealed linearly to 0 over 10 M robot-steps (the run ends there).
ANNEAL="--hp learning_rate=linear:3.0e-4 --timesteps 10000000"

# ppo_robust.yaml as it was before its epochs were cut (issue 18, item 1): 64 scenario
# copies, 10 epochs, the schedule over 10 M robot-steps: the ppo_robust_e10 rows.
E10="--n-envs 64 --hp n_epochs=10 --timesteps 10000000"

train_jobs() {
  # scenario  row  minutes  [extra arguments]            (longest first, for the job queue)
  # ppo.yaml trained with the test split's sensor and actuation noise
  for s in 0 1 2; do echo "triangle ppo_noise 15 $NOISE"; done
  # ... with the learning rate annealed linearly to 0 over 10 M robot-steps
  for s in 0 1 2; do echo "triangle ppo_noiselin 15 $NOISE $ANNEAL"; done
  # ... and with target_kl=0.02
  for s in 0 1 2; do echo "triangle ppo_noisekl 15 $NOISE $ANNEAL --hp target_kl=0.02"; done
  # ... with 64 copies and 64-step rollouts (ppo_robust.yaml before issue 18's item 1 cut
  # its epochs: 10 epochs, 10 M robot-steps)
  for s in 0 1 2; do echo "triangle ppo_robust_e10 15 --config baselines/configs/ppo_robust.yaml $E10"; done
  # the shipped ppo_robust.yaml: 128 copies, at most 3 epochs, 40 M robot-steps
  for s in 0 1 2; do echo "triangle ppo_robust 15 --config baselines/configs/ppo_robust.yaml"; done
  # ppo.yaml with the obstacle moved about at every reset (+-0.2 m, +-0.5 m per axis)
  for s in 0 1 2; do echo "triangle_obstacle ppo_jitter 15 --set obstacle_jitter=0.2"; done
  for s in 0 1 2; do echo "triangle_obstacle ppo_jitter50 15 --set obstacle_jitter=0.5"; done
  for s in 0 1 2; do echo "triangle ppo15 15"; done
  # ... in the residual action mode (a bounded correction of Algorithm III.1's controls)
  for s in 0 1 2; do echo "procedural generalist_residual 30 $GENERALIST $MIX $PLAIN --set action_mode=residual"; done
  for s in 0 1 2; do echo "procedural generalist_mix 35 $GENERALIST $MIX $PLAIN"; done
  # ... trained through the certificate, 30 % of the drawn obstacles across a track
  for s in 0 1 2; do
    echo "procedural generalist_shield 35 $GENERALIST $MIX $PLAIN $SHIELD --set procedural.blocking_obstacles=0.3"
  done
  for s in 0 1 2; do echo "procedural generalist 25 $GENERALIST $PLAIN"; done
  for s in 0 1 2; do echo "triangle_obstacle ppo_fast 12 $FAST"; done
  for s in 0 1 2; do echo "triangle ppo_fast 12 $FAST"; done
  for s in 0 1 2; do echo "triangle_obstacle ppo_plain 15 $PLAIN"; done
  for s in 0 1 2; do echo "triangle_obstacle ppo 10"; done
  # procedural: its training spacings (0.5-0.75 m) leave no room for +-0.25 m starts
  for s in 0 1 2; do echo "procedural ppo_plain 8 --set init_position_noise=0.05 $PLAIN"; done
  for s in 0 1 2; do
    echo "procedural residual 15 --set init_position_noise=0.05 --set action_mode=residual $PLAIN"
  done
  for s in 0 1 2; do echo "triangle ppo_plain 8 $PLAIN"; done
  for s in 0 1 2; do echo "triangle ppo 8"; done
  for s in 0 1 2; do echo "triangle_obstacle residual 8 --set action_mode=residual $PLAIN"; done
  for s in 0 1 2; do echo "triangle residual 6 --set action_mode=residual $PLAIN"; done
}

one_run() {  # scenario row minutes seed [extra arguments...]
  local scenario=$1 row=$2 minutes=$3 seed=$4
  local dir="$OUT/$scenario/${row}_s$seed"
  # the log goes to $OUT/logs/ (beside the run it would match the compare step's globs)
  local log="$OUT/logs/${scenario}_${row}_s$seed.log"
  mkdir -p "$OUT/logs"
  if ! python -m baselines.train --algo ppo --scenario "$scenario" --seed "$seed" \
      --max-minutes "$minutes" --no-progress --run-dir "$dir" "${@:5}" > "$log" 2>&1; then
    echo "FAILED $dir (see $log)"
    return 1
  fi
  rm -rf "$dir/checkpoints" "$dir/tb"
  echo "done $dir"
}
export -f one_run
export OUT

case ${1:-} in
  train)
    # one line per run: scenario row minutes seed [arguments] (no trailing blank: xargs -L
    # would join the next line); "train SCENARIO [ROW]" runs only those
    train_jobs | awk '{c[$1" "$2]++; $3 = $3 " " c[$1" "$2]-1; print}' |
      awk -v only="${2:-}" -v row="${3:-}" '(only == "" || $1 == only) && (row == "" || $2 == row)' |
      xargs -P "$JOBS" -L 1 bash -c 'mkdir -p "$OUT/$0"; one_run "$0" "$@"'
    ;;
  rllib)
    dir="$OUT/triangle/rllib_ppo_s0"
    mkdir -p "$OUT/triangle"
    mkdir -p "$OUT/logs"
    python -m baselines.train --framework rllib --algo ppo --scenario triangle --seed 0 \
        --num-env-runners 2 --max-minutes 30 --no-progress --run-dir "$dir" \
        > "$OUT/logs/triangle_rllib_ppo_s0.log" 2>&1
    rm -rf "$dir/checkpoints" "$dir/tb"
    ;;
  robotarium)
    # residual PPO on triangle's Robotarium preset (the barrier off while training), then the
    # table of the expert and that run, barrier off and on (results/robotarium/table.md)
    mkdir -p "$OUT/robotarium"
    # (one_run files it under $OUT/robotarium/; the later --scenario is the one train uses)
    one_run robotarium triangle_residual 10 0 --scenario triangle --set preset=robotarium \
        --set action_mode=residual --set safety=none --set init_position_noise=0.02 \
        --set init_heading_noise=0.5 $PLAIN
    python results/robotarium_table.py --out "$OUT/robotarium"
    ;;
  generalist)
    # every generalist run zero-shot on every scenario, beside the expert (same layout)
    for row in generalist generalist_mix generalist_residual generalist_shield; do
      for split in train test; do
        python results/generalist_table.py --row "$row" --split "$split" --out "$OUT/procedural"
      done
    done
    # ... and every policy through the certificate with obstacle rows (--barrier)
    for row in generalist_mix generalist_residual generalist_shield; do
      for split in train test; do
        python results/generalist_table.py --row "$row" --split "$split" --barrier \
            --out "$OUT/procedural"
      done
    done
    # generalist_shield on episodes its own evaluation never saw (seeds 424242+), and on
    # procedural's draws at every team size from 3 to 9
    for split in train test; do
      python results/generalist_table.py --row generalist_shield --split "$split" --barrier \
          --seed 424242 --out "$OUT/procedural"
      python results/generalist_table.py --row generalist_shield --split "$split" --barrier \
          --scenarios '' --procedural-sizes 3,4,5,6,7,8,9 --out "$OUT/procedural"
    done
    ;;
  compare)
    for split in train test; do
      rllib=()
      [[ -d $OUT/triangle/rllib_ppo_s0 ]] && rllib=(--run "$OUT/triangle/rllib_ppo_s0")
      python -m baselines.compare --scenario triangle --split "$split" \
          --episodes "$EPISODES" --seed "$SEED" \
          --group ppo="$OUT/triangle/ppo_s*" --group ppo_plain="$OUT/triangle/ppo_plain_s*" \
          --group residual="$OUT/triangle/residual_s*" \
          --group ppo_fast="$OUT/triangle/ppo_fast_s*" \
          --group ppo15="$OUT/triangle/ppo15_s*" \
          --group ppo_noise="$OUT/triangle/ppo_noise_s*" \
          --group ppo_noiselin="$OUT/triangle/ppo_noiselin_s*" \
          --group ppo_noisekl="$OUT/triangle/ppo_noisekl_s*" \
          --group ppo_robust_e10="$OUT/triangle/ppo_robust_e10_s*" \
          --group ppo_robust="$OUT/triangle/ppo_robust_s*" \
          "${rllib[@]}" --run random --out-dir "$OUT/triangle/compare_$split"
      python -m baselines.compare --scenario triangle_obstacle --split "$split" \
          --episodes "$EPISODES" --seed "$SEED" \
          --group ppo="$OUT/triangle_obstacle/ppo_s*" \
          --group ppo_plain="$OUT/triangle_obstacle/ppo_plain_s*" \
          --group residual="$OUT/triangle_obstacle/residual_s*" \
          --group ppo_fast="$OUT/triangle_obstacle/ppo_fast_s*" \
          --group ppo_jitter="$OUT/triangle_obstacle/ppo_jitter_s*" \
          --group ppo_jitter50="$OUT/triangle_obstacle/ppo_jitter50_s*" \
          --run random --out-dir "$OUT/triangle_obstacle/compare_$split"
      python -m baselines.compare --scenario procedural --split "$split" \
          --episodes "$EPISODES" --seed "$SEED" \
          --group ppo_plain="$OUT/procedural/ppo_plain_s*" \
          --group generalist="$OUT/procedural/generalist_s*" \
          --group generalist_mix="$OUT/procedural/generalist_mix_s*" \
          --group generalist_residual="$OUT/procedural/generalist_residual_s*" \
          --group residual="$OUT/procedural/residual_s*" \
          --run random --out-dir "$OUT/procedural/compare_$split"
    done
    ;;
  *)
    echo "usage: bash results/regenerate.sh train|rllib|compare|robotarium|generalist" >&2
    exit 2
    ;;
esac
