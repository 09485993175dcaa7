#!/usr/bin/env bash
# tests/cli_signals.sh on real data: the bunny's res2 (8,171 vertices).
set -euo pipefail
export PPRT_CLI_MESH="${PPRT_DATA_DIR:?}/meshes/bun_zipper_res2.ply"
[ -f "$PPRT_CLI_MESH" ] || { echo "FAIL: missing data file $PPRT_CLI_MESH"; exit 1; }
exec bash "${PPRT_SOURCE_DIR:?}/tests/cli_signals.sh"
