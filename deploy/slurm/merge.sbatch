#!/usr/bin/env bash
# The merge of a sharded encode, after every array task (see submit.sh).
#SBATCH --job-name=lfm-merge
#SBATCH --cpus-per-task=1
set -euo pipefail
: "${LFM_PARTS:?} ${LFM_OUT:?} ${LFM_CAPTURE:?}"
exec "${LFM_BIN:-lfm}" merge "$LFM_PARTS" -o "$LFM_OUT" --capture "$LFM_CAPTURE"
