#!/usr/bin/env bash
# The 3-epoch runs of 2026-12-25 (issue 18, item 1), two at a time, one core each:
# seeds 0 and 1 beside each other, then seed 2 beside the v1 code (a worktree of commit
# 90ce78c at /tmp/v1wt, its own ppo.yaml, two 5-minute runs one after the other).
#   bash results/probes/rate_e3_side_by_side.sh NAME [extra baselines.train arguments]
# robust_e3b1k (moved to results/triangle/ppo_robust_s*): --n-envs 128 --hp n_epochs=3
#   --timesteps 40000000 on ppo_robust.yaml as it then was (64 copies, 10 epochs, 10 M):
#   today's file with no extra arguments
# robust_e3: the same with --hp batch_size=4096
set -euo pipefail
cd /work/main
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 TMPDIR=/tmp
PY=/work/main/.venv/bin/python
name=$1; shift
run() {  # seed
  $PY -m baselines.train --algo ppo --config baselines/configs/ppo_robust.yaml --scenario triangle \
    --seed "$1" --max-minutes 15 --no-progress --run-dir "results/probes/${name}_s$1" "${@:2}" \
    > "results/probes/${name}_s$1.log" 2>&1
  rm -rf "results/probes/${name}_s$1/checkpoints" "results/probes/${name}_s$1/tb"
}
v1() {  # seed
  (cd /tmp/v1wt && $PY -m baselines.train --algo ppo --scenario triangle --seed "$1" \
    --max-minutes 5 --no-progress --run-dir "/work/main/results/probes/rate_v1code_${name}pair_s$1" \
    > "/work/main/results/probes/rate_v1code_${name}pair_s$1.log" 2>&1)
}
run 0 "$@" & run 1 "$@" & wait
run 2 "$@" & (v1 0; v1 1) & wait
