#!/usr/bin/env bash
# Submits a sharded encode as a Slurm job array and its merge as a job
# that waits for it:
#
#   deploy/slurm/submit.sh CAPTURE PARTS OUT.lfm N [lfm encode flags…]
#
# A survey job reads every photo once (`lfm encode CAPTURE --survey -o
# PARTS`); then array task I runs `lfm encode CAPTURE --shard I/N -o
# PARTS`, which samples only its shard's triangles; the merge `lfm merge
# PARTS -o OUT.lfm` runs once every task has succeeded (each job waits
# for the one before with --dependency=afterok). CAPTURE and PARTS must be on storage every node
# sees (the cluster's shared file system); OUT.lfm is then an ordinary
# file for any static host or object store. Prints the two job ids. A task
# that fails cancels that merge (its dependency can no longer be met);
# rerun the failed tasks alone with LFM_ARRAY=I[,J…] and the same
# arguments: only those tasks are submitted (the survey too if its file
# is missing), and a merge after them, which finds the other shards' parts
# in PARTS. Prints the three job ids (a "-" for a survey not needed). (Tasks lost to a node failure
# Slurm requeues by itself: --requeue.) Extra sbatch options (partition,
# account, time, memory) go in LFM_SBATCH_OPTS; LFM_BIN names the lfm
# binary (default: lfm on PATH).
set -euo pipefail
if [ $# -lt 4 ]; then
  sed -n '2,24p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
fi
capture=$(cd "$1" && pwd)
parts=$(mkdir -p "$2" && cd "$2" && pwd)
out=$(cd "$(dirname "$3")" && pwd)/$(basename "$3")
n=$4
shift 4
case "$n" in ''|*[!0-9]*|0) echo "N must be a positive integer, not $n" >&2; exit 2 ;; esac
here=$(cd "$(dirname "$0")" && pwd)
export LFM_BIN=${LFM_BIN:-$(command -v lfm || echo lfm)}
export LFM_CAPTURE=$capture LFM_PARTS=$parts LFM_OUT=$out LFM_SHARDS=$n
export LFM_ENCODE_FLAGS="$*"
survey=-
after=()
if [ -z "${LFM_ARRAY:-}" ] || [ ! -f "$parts/survey.lfmsurvey" ]; then
  # shellcheck disable=SC2086
  survey=$(sbatch --parsable --export=ALL ${LFM_SBATCH_OPTS:-} \
    --output="$parts/survey-%j.log" "$here/survey.sbatch")
  after=(--dependency=afterok:"$survey" --kill-on-invalid-dep=yes)
fi
# shellcheck disable=SC2086
array=$(sbatch --parsable --array="${LFM_ARRAY:-0-$((n - 1))}" "${after[@]}" --export=ALL \
  ${LFM_SBATCH_OPTS:-} --output="$parts/encode-%A_%a.log" "$here/encode.sbatch")
# shellcheck disable=SC2086
merge=$(sbatch --parsable --dependency=afterok:"$array" --kill-on-invalid-dep=yes --export=ALL \
  ${LFM_SBATCH_OPTS:-} --output="$parts/merge-%j.log" "$here/merge.sbatch")
echo "$survey $array $merge"
