#!/bin/bash
# A sweep as a Slurm job array: array task K of N runs the slice K/N of a
# family's sample (the samples i with i % N == K) and writes its rows to
# OUT/runs-K-of-N.csv; `sweep --merge OUT` merges the slices. From the
# repository root, on a file system the nodes share:
#
#   cargo build --release --example sweep
#   sbatch --wait --array=0-15 cluster/sweep.sbatch --samples 2000
#   ./target/release/examples/sweep --merge out/shards --out out/merged
#
# Options, each also taken from the environment variable in brackets:
#   --family FILE  the family [FAMILY]; default scenarios/families/mixed.toml
#   --samples S    the whole sweep's sample size [SAMPLES]; default 2000
#   --shards N     the number of shards [SHARDS]; default the array's size,
#                  which must then run from 0 to N - 1
#   --out DIR      the shards' directory [OUT]; default out/shards
#   --bin FILE     the sweep binary [SWEEP_BIN];
#                  default target/release/examples/sweep
#   --threads T    worker threads [THREADS]; default the task's CPUs
#   -- ARGS        further options of the sweep (--schedulers, --seed, ...)
# Relative paths are relative to the directory sbatch ran in.
#
# A shard that fails or is killed leaves no runs-K-of-N.csv (its rows are
# written under runs-K-of-N.csv.part and renamed when complete); the merge
# then names it and prints the sbatch command that reruns it (with
# --array=K,... and the options above). Options given to sbatch on its
# command line other than --cpus-per-task and --partition are not in that
# command: put them in #SBATCH lines or SBATCH_* variables.
#SBATCH --job-name=arm-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=8
#SBATCH --time=02:00:00
#SBATCH --output=sweep-%A_%a.log
set -euo pipefail

# The arguments as scontrol shows them after the script's path.
given="$*"
family=${FAMILY:-scenarios/families/mixed.toml}
samples=${SAMPLES:-2000}
shards=${SHARDS:-}
out=${OUT:-out/shards}
bin=${SWEEP_BIN:-target/release/examples/sweep}
threads=${THREADS:-}
extra=()
while [ $# -gt 0 ]; do
    case $1 in
        --family | --samples | --shards | --out | --bin | --threads)
            if [ $# -lt 2 ]; then
                echo "sweep.sbatch: $1 needs a value" >&2
                exit 2
            fi
            case $1 in
                --family) family=$2 ;;
                --samples) samples=$2 ;;
                --shards) shards=$2 ;;
                --out) out=$2 ;;
                --bin) bin=$2 ;;
                --threads) threads=$2 ;;
            esac
            shift 2
            ;;
        --)
            shift
            extra=("$@")
            break
            ;;
        *)
            echo "sweep.sbatch: unknown option \`$1\` (see the comments at the top of the script)" >&2
            exit 2
            ;;
    esac
done

if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "sweep.sbatch: not an array task: submit it with sbatch --array=0-(N-1)" >&2
    exit 2
fi
if [ -z "$shards" ]; then
    if [ "$SLURM_ARRAY_TASK_MIN" -ne 0 ] ||
        [ "$SLURM_ARRAY_TASK_MAX" -ne $((SLURM_ARRAY_TASK_COUNT - 1)) ]; then
        echo "sweep.sbatch: the array is not 0-(N-1) (it has $SLURM_ARRAY_TASK_COUNT tasks" \
            "from $SLURM_ARRAY_TASK_MIN to $SLURM_ARRAY_TASK_MAX): give --shards N" >&2
        exit 2
    fi
    shards=$SLURM_ARRAY_TASK_COUNT
fi
if [ "$SLURM_ARRAY_TASK_ID" -ge "$shards" ]; then
    echo "sweep.sbatch: array task $SLURM_ARRAY_TASK_ID is not a shard of $shards" \
        "(the array's indices run from 0 to N - 1)" >&2
    exit 2
fi
threads_given=$threads
threads=${threads:-${SLURM_CPUS_PER_TASK:-$(nproc)}}
if [ ! -x "$bin" ]; then
    echo "sweep.sbatch: no sweep binary at $bin (cargo build --release --example sweep," \
        "or give --bin)" >&2
    exit 2
fi

# The command that reruns shards, for the merge to print: this script with
# every setting explicit and {indices} for the array.
script=$({ scontrol show job "$SLURM_JOB_ID" 2>/dev/null || true; } | sed -n 's/^ *Command=//p' | head -n 1)
[ -n "$given" ] && script=${script%" $given"}
script=${script:-cluster/sweep.sbatch}
rerun="sbatch --array={indices}"
[ -n "${SLURM_CPUS_PER_TASK:-}" ] && rerun+=" --cpus-per-task=$SLURM_CPUS_PER_TASK"
[ -n "${SLURM_JOB_PARTITION:-}" ] && rerun+=" --partition=$(printf %q "$SLURM_JOB_PARTITION")"
rerun+=" $(printf %q "$script")"
rerun+=" --family $(printf %q "$family") --samples $samples --shards $shards"
rerun+=" --out $(printf %q "$out") --bin $(printf %q "$bin")"
[ -n "$threads_given" ] && rerun+=" --threads $(printf %q "$threads_given")"
if [ ${#extra[@]} -gt 0 ]; then
    rerun+=" --$(printf ' %q' "${extra[@]}")"
fi
export SWEEP_RERUN=$rerun

exec "$bin" "$family" \
    --samples "$samples" \
    --shard "$SLURM_ARRAY_TASK_ID/$shards" \
    --threads "$threads" \
    --out "$out" \
    --quiet \
    ${extra[@]+"${extra[@]}"}
