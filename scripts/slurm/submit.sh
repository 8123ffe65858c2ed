#!/bin/bash
# Submit an `ehc campaign` to Slurm: an array of SHARDS shard tasks, each on CPUS cores, then a
# merge job that runs once every task succeeded. Prints the two job ids.
#
#   scripts/slurm/submit.sh --runs 100000 --shards 50 --cpus 8 --out /scratch/$USER/campaign \
#       [--seed S] [--scenario FILE] [--config FILE] [--duration S] [--bin PATH] [-- SBATCH_ARGS...]
#
# Arguments after `--` go to both sbatch calls (e.g. --partition=..., --account=...).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
shards='' cpus=4
export EHC_BIN=${EHC_BIN:-target/release/ehc}
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) export EHC_RUNS=$2; shift 2 ;;
        --shards) shards=$2; shift 2 ;;
        --cpus) cpus=$2; shift 2 ;;
        --out) export EHC_OUT=$2; shift 2 ;;
        --seed) export EHC_SEED=$2; shift 2 ;;
        --scenario) export EHC_SCENARIO=$2; shift 2 ;;
        --config) export EHC_CONFIG=$2; shift 2 ;;
        --duration) export EHC_DURATION=$2; shift 2 ;;
        --bin) export EHC_BIN=$2; shift 2 ;;
        --) shift; break ;;
        *) echo "submit.sh: unknown argument $1" >&2; exit 2 ;;
    esac
done
: "${EHC_RUNS:?--runs is required}" "${EHC_OUT:?--out is required}" "${shards:?--shards is required}"
[ -x "$EHC_BIN" ] || { echo "submit.sh: $EHC_BIN is not an executable (cargo build --release, or --bin)" >&2; exit 2; }
export EHC_SHARDS=$shards
mkdir -p "$EHC_OUT"
array=$(sbatch --parsable --export=ALL --array=0-$((shards - 1)) --cpus-per-task="$cpus" \
    --chdir="$PWD" "$@" "$here/campaign.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --export=ALL --dependency=afterok:"$array" --kill-on-invalid-dep=yes \
    --chdir="$PWD" "$@" "$here/merge.sbatch")
echo "array job $array ($shards shards x $cpus cpus), merge job $merge -> $EHC_OUT/merged"
