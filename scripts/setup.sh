#!/usr/bin/env bash
# Installs what granpack needs (Debian packages, only those missing) and builds it in
# build/ (Release). Idempotent: a second run only rebuilds what changed.
#   scripts/setup.sh            install + build
#   GRANPACK_NO_INSTALL=1 ...   build only
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(build-essential cmake ninja-build pkg-config
          libtbb-dev libhdf5-dev hdf5-tools libopenmpi-dev openmpi-bin
          nlohmann-json3-dev libgtest-dev libcli11-dev librandom123-dev libgsl-dev zlib1g-dev
          gnuplot-nox)

if [[ "${GRANPACK_NO_INSTALL:-0}" != 1 ]]; then
  missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    echo "granpack setup: installing ${missing[*]}"
    SUDO=""
    [[ $(id -u) -ne 0 ]] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
fi

GEN=()
command -v ninja >/dev/null && GEN=(-G Ninja)
# CI (CI=true) builds with warnings as errors: a warning fails the submission.
WERROR=OFF
[[ "${CI:-}" == true ]] && WERROR=ON
if [[ ! -f build/CMakeCache.txt ]]; then
  cmake -S . -B build "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release -DGRANPACK_WERROR=$WERROR >/dev/null
fi
cmake --build build -j "$(nproc)"
