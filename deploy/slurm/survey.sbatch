#!/usr/bin/env bash
# The survey of a sharded encode: every photo read once (poses, exposure,
# sample counts) into PARTS/survey.lfmsurvey, before the array (see submit.sh).
#SBATCH --job-name=lfm-survey
#SBATCH --requeue
set -euo pipefail
: "${LFM_CAPTURE:?} ${LFM_PARTS:?}"
# shellcheck disable=SC2086
exec "${LFM_BIN:-lfm}" encode "$LFM_CAPTURE" --survey -o "$LFM_PARTS" ${LFM_ENCODE_FLAGS:-}
