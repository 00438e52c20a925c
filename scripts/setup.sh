#!/usr/bin/env bash
# Installs the Debian packages the project needs, then configures and builds Release.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends build-essential cmake libeigen3-dev libxsimd-dev xtl-dev \
    libtbb-dev libbenchmark-dev libgtest-dev libcli11-dev libtomlplusplus-dev >/dev/null
fi
cmake --preset release >/dev/null
cmake --build --preset release -j"$(nproc)"
