#!/bin/bash
# A sweep on a Slurm cluster, one shard per array task (docs/EXPLORATION.md, "On a cluster"):
#
#   sbatch --array=1-16 configs/sweeps/vvsim-sweep.sbatch configs/sweeps/throughput.ron out/sweeps/throughput
#   # when the array is done (every task writes its points into the same folder):
#   vvsim merge out/sweeps/throughput --out out/sweeps/throughput
#
# vvsim reads SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT and SLURM_ARRAY_TASK_MIN itself
# and runs the points whose index ≡ task − min mod count, so nothing here computes a shard.
# A task that is killed or times out loses only the points it was running: submit the
# array again (complete points are skipped) or run `vvsim sweep FILE --out DIR` once.
# Give each task its own DIR (e.g. DIR/shard-$SLURM_ARRAY_TASK_ID) when the folders are not
# on a shared file system, then `vvsim merge DIR/shard-* --out DIR/merged`.
#SBATCH --job-name=vvsim-sweep
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=vvsim-sweep-%A_%a.out
set -euo pipefail
SWEEP=${1:?usage: sbatch --array=1-N vvsim-sweep.sbatch SWEEP.ron OUT_DIR}
OUT=${2:?usage: sbatch --array=1-N vvsim-sweep.sbatch SWEEP.ron OUT_DIR}
VVSIM=${VVSIM:-vvsim}
exec "$VVSIM" sweep "$SWEEP" --out "$OUT" --jobs "${SLURM_CPUS_PER_TASK:-1}"
