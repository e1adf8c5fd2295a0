#!/usr/bin/env bash
# Installs what formica-c's header check and the C firmware need (docs/integration.md);
# idempotent, installs only what is missing. Called by the repository's setup.sh.
#   cbindgen                     formica-c/include/formica.h (formica-c/check.sh)
#   gcc-arm-none-eabi, newlib    the C firmware for QEMU netduinoplus2 and microbit
#   cc                           formica-c's host C test
set -euo pipefail
missing=()
command -v cbindgen >/dev/null || missing+=(cbindgen)
command -v arm-none-eabi-gcc >/dev/null || missing+=(gcc-arm-none-eabi binutils-arm-none-eabi)
[ -e /usr/lib/arm-none-eabi/newlib/libc.a ] || [ -e /usr/lib/arm-none-eabi/lib/libc.a ] || missing+=(libnewlib-arm-none-eabi)
command -v cc >/dev/null || missing+=(gcc libc6-dev)
command -v qemu-system-arm >/dev/null || missing+=(qemu-system-arm)
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
