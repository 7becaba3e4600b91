#!/usr/bin/env bash
# Installs every dependency of Traverse from Debian 12 packages (and, for the
# web front end, npm). Idempotent: packages already present are skipped, so
# `make demo` / `make test` can call it on every run at little cost.
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build pkg-config clang libclang-rt-14-dev
  # lint (ctest label "lint"): scripts/check_layers.py, clang-tidy
  python3 clang-tidy
  # libraries
  libeigen3-dev libopencv-dev libopencv-contrib-dev libceres-dev libgdal-dev gdal-bin libproj-dev proj-bin
  libpng-dev libspdlog-dev libfmt-dev libcli11-dev nlohmann-json3-dev libcpp-httplib-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} Debian packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
