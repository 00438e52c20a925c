#!/usr/bin/env bash
# Installs the Debian packages the project needs (Open MPI spreads studies over ranks,
# python3-matplotlib draws the figures, python3-vtk9 lets the tests read the ParaView files back,
# clang builds the fuzz targets),
# then configures and builds Release.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends build-essential cmake libeigen3-dev libxsimd-dev xtl-dev \
    libtbb-dev libbenchmark-dev libgtest-dev libcli11-dev libtomlplusplus-dev libnlopt-dev libnlopt-cxx-dev \
    libopenmpi-dev openmpi-bin \
    python3 python3-matplotlib python3-vtk9 clang libclang-rt-14-dev >/dev/null
fi
cmake --preset release >/dev/null
cmake --build --preset release -j"$(nproc)"
