#!/bin/bash
# One shard of an `ehc campaign` as a Slurm array task. Submit with scripts/slurm/submit.sh,
# which also queues the merge job after it; by hand:
#   sbatch --array=0-$((SHARDS-1)) --cpus-per-task=8 scripts/slurm/campaign.sbatch
# Task K of the array runs shard K/N of the campaign (`--shard auto` reads SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT) on its --cpus-per-task threads, into $EHC_OUT/shard-K. `--resume`
# makes a requeued or resubmitted task continue where it stopped (Slurm's SIGTERM at the time
# limit stops it cleanly, every finished run kept). The array must be numbered 0..N-1 with no
# step.
#
# Environment (exported by submit.sh; defaults in brackets):
#   EHC_BIN       the ehc binary                                   [target/release/ehc]
#   EHC_OUT       campaign folder on shared storage                [required]
#   EHC_RUNS      runs of the whole campaign                       [required]
#   EHC_SEED      first seed                                       [the scenario's core.seed]
#   EHC_SCENARIO  scenario file                                    [configs/scenarios/default.toml]
#   EHC_CONFIG    base configuration                               [configs/default.toml]
#   EHC_DURATION  simulated seconds per run                        [the scenario's]
#SBATCH --job-name=ehc-campaign
#SBATCH --cpus-per-task=4
#SBATCH --mem-per-cpu=1G
#SBATCH --time=02:00:00
#SBATCH --output=ehc-campaign-%A_%a.log
set -euo pipefail
: "${EHC_OUT:?set EHC_OUT to the campaign folder}" "${EHC_RUNS:?set EHC_RUNS to the run count of the campaign}"
bin=${EHC_BIN:-target/release/ehc}
args=(campaign --runs "$EHC_RUNS" --shard auto --resume --no-plots
      --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$EHC_OUT/shard-$SLURM_ARRAY_TASK_ID")
[ -n "${EHC_SEED:-}" ] && args+=(--seed "$EHC_SEED")
[ -n "${EHC_SCENARIO:-}" ] && args+=(--scenario "$EHC_SCENARIO")
[ -n "${EHC_CONFIG:-}" ] && args+=(--config "$EHC_CONFIG")
[ -n "${EHC_DURATION:-}" ] && args+=(--duration "$EHC_DURATION")
echo "task $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT on $(hostname): $bin ${args[*]}"
# srun makes the shard a job step: Slurm's signals reach it and its usage is accounted.
exec srun --cpus-per-task="${SLURM_CPUS_PER_TASK:-1}" "$bin" "${args[@]}"
