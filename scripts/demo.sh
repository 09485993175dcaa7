#!/usr/bin/env bash
# The main job: installs dependencies, builds, and bakes the embedded default scene progressively
# under the embedded sky (pprt demo), writing pprt-demo/T.L{r}.pprt, radiance.L{r}.ply and a render.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release > /dev/null
cmake --build build -j"${PPRT_JOBS:-2}"
./build/apps/pprt demo "$@"
