#!/usr/bin/env bash
# tests/cli_bake.sh on real data: the bunny's res4 (453 vertices) relit under the Eucalyptus Grove cross.
set -euo pipefail
export PPRT_CLI_MESH="${PPRT_DATA_DIR:?}/meshes/bun_zipper_res4.ply" PPRT_CLI_ENV="$PPRT_DATA_DIR/envmaps/rnl_cross.hdr"
for f in "$PPRT_CLI_MESH" "$PPRT_CLI_ENV"; do [ -f "$f" ] || { echo "FAIL: missing data file $f"; exit 1; }; done
exec bash "${PPRT_SOURCE_DIR:?}/tests/cli_bake.sh"
