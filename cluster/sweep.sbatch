#!/bin/bash
# A large sweep as a Slurm job array: task K of N runs the slice K/N of the
# sample; a dependent job merges the slices.
#
#   cargo build --release --example sweep            # once, on a shared file system
#   JOB=$(sbatch --parsable cluster/sweep.sbatch)
#   sbatch --dependency=afterok:$JOB --wrap \
#     "./target/release/examples/sweep --merge out/shards/runs-*-of-16.csv --out out/merged"
#
# Change --array and the family, sample size and output below as needed;
# the array's indices must run from 0 to N - 1.
#SBATCH --job-name=arm-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=8
#SBATCH --time=02:00:00
#SBATCH --output=out/logs/sweep-%A_%a.log
set -euo pipefail
FAMILY=${FAMILY:-scenarios/families/mixed.toml}
SAMPLES=${SAMPLES:-2000}
./target/release/examples/sweep "$FAMILY" \
  --samples "$SAMPLES" \
  --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
  --threads "${SLURM_CPUS_PER_TASK}" \
  --out out/shards \
  --quiet
