#!/usr/bin/env bash
# One shard of a sharded encode: array task I of N (see submit.sh).
#SBATCH --job-name=lfm-encode
#SBATCH --requeue
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${LFM_CAPTURE:?} ${LFM_PARTS:?} ${LFM_SHARDS:?}"
i=${SLURM_ARRAY_TASK_ID:?run as an array task}
# shellcheck disable=SC2086
exec "${LFM_BIN:-lfm}" encode "$LFM_CAPTURE" --shard "$i/$LFM_SHARDS" -o "$LFM_PARTS" ${LFM_ENCODE_FLAGS:-}
