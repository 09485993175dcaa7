#!/usr/bin/env bash
# Runs one entry of the real-data suite (the command given) when $PPRT_DATA_DIR names a folder.
# Without the data the entry is reported skipped, with the reason, through ctest's SKIP_RETURN_CODE
# (77): never passed. PPRT_NO_SKIP=1 (set by .ci/run, which has the data) makes that a failure.
set -euo pipefail
dir="${PPRT_DATA_DIR:-}"
if [ -z "$dir" ] || [ ! -d "$dir" ]; then
  if [ "${PPRT_NO_SKIP:-0}" = 1 ]; then
    echo "FAIL: the real-data suite needs PPRT_DATA_DIR; '$dir' is not a folder (PPRT_NO_SKIP=1)"
    exit 1
  fi
  echo "skipped: the real-data suite needs PPRT_DATA_DIR (default ../shared/data); '$dir' is not a folder"
  exit 77
fi
export PPRT_DATA_SUITE=1  # tests/support.cpp: only data-suite entries may read the real data
exec "$@"
