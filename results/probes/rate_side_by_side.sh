#!/usr/bin/env bash
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 TMPDIR=/tmp
PY=/work/main/.venv/bin/python
v1() { (cd /tmp/v1wt && $PY -m baselines.train --algo ppo --scenario triangle --seed $1 --max-minutes 5 --no-progress --run-dir /tmp/rate/v1_s$1 > /tmp/rate/v1_s$1.log 2>&1); }
robust() { (cd /work/main && $PY -m baselines.train --algo ppo --config baselines/configs/ppo_robust.yaml --seed $1 --no-progress --run-dir /tmp/rate/robust_s$1 > /tmp/rate/robust_s$1.log 2>&1); }
cur() { (cd /work/main && $PY -m baselines.train --algo ppo --scenario triangle --seed $1 --max-minutes 5 --no-progress --run-dir /tmp/rate/cur_s$1 > /tmp/rate/cur_s$1.log 2>&1); }
v1 0 & robust 0 & wait
v1 1 & cur 1 & wait
v1 2 & robust 1 & wait
echo ALLDONE > /tmp/rate/done
