#!/bin/bash
# Merge the shards of a campaign (queued by submit.sh with --dependency=afterok on the array):
# checks the shards are one campaign with every seed recorded once, then writes summary.json and
# the plots into $EHC_OUT/merged. Environment as campaign.sbatch (EHC_BIN, EHC_OUT, EHC_SHARDS).
#SBATCH --job-name=ehc-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=ehc-merge-%j.log
set -euo pipefail
: "${EHC_OUT:?set EHC_OUT}" "${EHC_SHARDS:?set EHC_SHARDS to the task count of the array}"
bin=${EHC_BIN:-target/release/ehc}
shards=()
for ((k = 0; k < EHC_SHARDS; k++)); do shards+=("$EHC_OUT/shard-$k"); done
exec "$bin" campaign merge "${shards[@]}" --out "$EHC_OUT/merged"
