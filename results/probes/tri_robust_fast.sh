#!/usr/bin/env bash
# probeA.sh SEED NAME [extra args]: ppo_robust with 128 x 32 rollouts, 2048 minibatches, 4 epochs
set -euo pipefail
cd /work/main
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 TMPDIR=/tmp
seed=$1 name=$2; shift 2
dir=results/probes/${name}_s$seed
.venv/bin/python -m baselines.train --algo ppo --config baselines/configs/ppo_robust.yaml --seed $seed \
  --n-envs 128 --hp n_steps=32 --hp batch_size=2048 --hp n_epochs=4 --no-progress --run-dir $dir "$@" > $dir.log 2>&1
rm -rf $dir/checkpoints $dir/tb
echo done $dir
