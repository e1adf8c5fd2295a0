#!/usr/bin/env bash
# Installs what building, testing and running FORMICA needs on a Debian machine that has only
# the Rust toolchain. Idempotent: installs only what is missing. Called by demo.sh and test.sh.
#   cmake, g++, libclang-dev   HiGHS (the `highs` crate builds it from C++ source, bindgen)
#   coinor-libcbc-dev          CBC (the `milp-cbc` method: the paper's time-limited solver)
#   qemu-system-arm, targets   the Cortex-M4F firmware (firmware/setup.sh)
set -euo pipefail
cd "$(dirname "$0")"
need=()
command -v cmake >/dev/null || need+=(cmake)
command -v g++ >/dev/null || need+=(g++)
ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1 || need+=(libclang-dev)
[ -e /usr/include/coin/CbcModel.hpp ] || [ -e /usr/include/coin-or/CbcModel.hpp ] || need+=(coinor-libcbc-dev)
command -v pkg-config >/dev/null || need+=(pkg-config)
if [ ${#need[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${need[@]}"
fi
bash firmware/setup.sh >/dev/null
bash firmware-c/setup.sh >/dev/null
