#!/usr/bin/env bash
# Installs every system dependency of pprt on Debian 12 (idempotent: apt-get skips what is there).
set -euo pipefail
PKGS=(
  build-essential cmake pkg-config git
  pocl-opencl-icd ocl-icd-opencl-dev opencl-headers clinfo
  libembree-dev libtbb-dev
  mpich libmpich-dev
  zlib1g-dev
  libopenmesh-dev
  libopenexr-dev libimath-dev
  catch2
  libcli11-dev libstb-dev nlohmann-json3-dev
  libpng-dev libfreetype-dev fonts-dejavu-core
  python3 python3-dev python3-pip python3-venv python3-matplotlib
  # pprt view: its HTTP server and three.js; its browser test (tests/view) runs headless Chromium
  # through selenium with Debian's Python
  libcpp-httplib-dev libjs-three
  chromium chromium-driver python3-selenium python3-pytest python3-numpy python3-pil
)
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
echo "pprt: system dependencies present"
