#!/usr/bin/env bash
# Lists what a test run skipped (ctest's "Not Run"/"Skipped", pytest's "skipped") and, under
# PPRT_NO_SKIP=1, fails if anything was.   check-skips.sh LOG ctest|pytest
set -euo pipefail
log="$1" kind="$2"
case "$kind" in
  ctest) skipped=$(grep -E '\*\*\*Skipped|Not Run' "$log" | sed -E 's/^ *[0-9]+\/[0-9]+ Test +#[0-9]+: ([^ ]+).*/\1/' | sort -u || true) ;;
  pytest) skipped=$(grep -E '^SKIPPED' "$log" || true) ;;
  *) echo "check-skips.sh: unknown kind $kind"; exit 2 ;;
esac
if [ -z "$skipped" ]; then
  echo "pprt: $kind: nothing skipped"
  exit 0
fi
echo "pprt: $kind skipped:"
echo "$skipped" | sed 's/^/  /'
# ctest keeps each test's output, a skipped one's reason included, in Testing/Temporary/LastTest.log.
if [ "$kind" = ctest ]; then
  last="$(dirname "$log")/Testing/Temporary/LastTest.log"
  [ -f "$last" ] && grep -h '^skipped: ' "$last" | sort -u | sed 's/^/  reason: /' || true
fi
if [ "${PPRT_NO_SKIP:-0}" = 1 ]; then
  echo "pprt: FAIL: PPRT_NO_SKIP=1 and $kind skipped tests"
  exit 1
fi
