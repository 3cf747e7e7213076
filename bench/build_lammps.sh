#!/usr/bin/env bash
# Builds the fair peer: LAMMPS from Debian's source package with the compiler flags
# granpack is built with (-O3 -march=native), the GRANULAR package and MPI, into
# bench/lammps-build/ (ignored by git). Prints the path of the binary.
#   bench/build_lammps.sh            # about 5 minutes on 2 cores
# Needs root for apt (adds a deb-src entry for the Debian archive when there is none).
set -euo pipefail
cd "$(dirname "$0")"
DEST=$PWD/lammps-build
if [[ -x $DEST/build/lmp ]]; then echo "$DEST/build/lmp"; exit 0; fi
mkdir -p "$DEST"

if ! grep -rqs '^Types:.*deb-src\|^deb-src' /etc/apt/sources.list /etc/apt/sources.list.d/; then
  cat > /etc/apt/sources.list.d/granpack-deb-src.sources <<'EOF'
Types: deb-src
URIs: http://deb.debian.org/debian
Suites: bookworm
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  apt-get update -qq
fi
command -v dpkg-source >/dev/null || apt-get install -y -qq dpkg-dev >/dev/null
command -v mpicxx >/dev/null || apt-get install -y -qq libopenmpi-dev >/dev/null

cd "$DEST"
if [[ ! -d src ]]; then
  apt-get source -qq lammps >/dev/null 2>&1 || apt-get source lammps
  mv "$(find . -maxdepth 1 -type d -name 'lammps-*' | head -1)" src
fi
cmake -S src/cmake -B build -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_FLAGS_RELEASE="-O3 -march=native" -DBUILD_MPI=on -DBUILD_OMP=off \
  -DPKG_GRANULAR=on -DLAMMPS_EXCEPTIONS=off -DBUILD_SHARED_LIBS=off >/dev/null
cmake --build build -j"$(nproc)" >/dev/null
echo "$DEST/build/lmp"
