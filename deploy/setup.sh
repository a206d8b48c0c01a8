#!/usr/bin/env bash
# Installs deltamap's Debian 12 build dependencies and builds it (Release)
# into ./build. Idempotent; run as root or with sudo available.
#   DELTAMAP_BUILD_DIR   build directory (default: build)
#   DELTAMAP_SKIP_APT=1  skip the package install (dependencies already present)
#   DELTAMAP_WITH_ASAN=1 also build the test suite and the libFuzzer targets
#                        with clang, AddressSanitizer and
#                        UndefinedBehaviorSanitizer into build-asan (the test
#                        command of the README runs both builds' tests, and
#                        the fuzz targets for a bounded time from their corpora)
set -euo pipefail
cd "$(dirname "$0")/.."

# libcairo2-dev: the evaluation report's figures; python3 and curl: the Python
# client's and the curl evaluation script's tests; python3-venv, python3-wheel
# and python3-numpy: the client installed by pip into a venv, offline, and
# its array answers; zlib1g-dev: the traverses' CRC-32; prometheus (with
# promtool): the alert rules' tests and the scrape test (policy-rc.d keeps
# the package from starting its own daemon); systemd: systemd-analyze rates
# the unit's hardening; chromium: the web console's test (headless);
# libstb-dev: `deltamap convert` decodes and resizes images; nginx, haproxy,
# etcd-server, etcd-client and python3-yaml: the loopback cluster test and
# the deploy/ manifests' test; libcli11-dev:
# the CLI's flag parsing; universal-ctags: the
# product-code size check (tests/lint/check_sizes.py); libyaml-cpp-dev: the
# OpenAPI spec test (tests/unit/api/spec_test.cc); clang-14, libclang-rt-14-dev
# and libomp-14-dev: the sanitizer build and the libFuzzer targets.
PACKAGES=(cmake g++ make pkg-config libflann-dev liblz4-dev libeigen3-dev libboost-dev librocksdb-dev
          nlohmann-json3-dev prometheus-cpp-dev libgtest-dev libgmock-dev libcairo2-dev python3 curl
          python3-venv python3-wheel python3-numpy zlib1g-dev prometheus systemd chromium libstb-dev libcli11-dev
          nginx haproxy etcd-server etcd-client python3-yaml
          universal-ctags libyaml-cpp-dev clang-14 libclang-rt-14-dev libomp-14-dev)

if [[ "${DELTAMAP_SKIP_APT:-0}" != 1 ]]; then
  SUDO=""
  if [[ "$(id -u)" != 0 ]]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  made_policy=0  # no daemon starts while installing (removed again after)
  if [[ ! -e /usr/sbin/policy-rc.d ]]; then
    printf '#!/bin/sh\nexit 101\n' | $SUDO tee /usr/sbin/policy-rc.d >/dev/null
    $SUDO chmod +x /usr/sbin/policy-rc.d
    made_policy=1
  fi
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}" >/dev/null
  if [[ "$made_policy" == 1 ]]; then $SUDO rm -f /usr/sbin/policy-rc.d; fi
fi

BUILD_DIR="${DELTAMAP_BUILD_DIR:-build}"
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" -j"$(nproc)"

if [[ "${DELTAMAP_WITH_ASAN:-0}" == 1 ]]; then
  # A build directory configured with another compiler cannot be reused.
  if [[ -f build-asan/CMakeCache.txt ]] && ! grep -q "CMAKE_CXX_COMPILER:.*clang++-14" build-asan/CMakeCache.txt; then
    rm -rf build-asan
  fi
  CXX=clang++-14 cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=Release -DDELTAMAP_SANITIZE=address,undefined \
        -DDELTAMAP_FUZZ=ON -DDELTAMAP_BUILD_BENCHMARKS=OFF >/dev/null
  cmake --build build-asan -j"$(nproc)"
fi
