#!/usr/bin/env bash
# Installs what the firmware's build, run and measurements need on a machine that has only
# the Rust toolchain (docs/firmware.md, "Setup"). Idempotent: installs only what is missing.
#   qemu-system-arm (Debian 12: QEMU 7.2, TCG plugins enabled), gcc (the QEMU plugin),
#   the thumbv7em-none-eabihf and thumbv6m-none-eabi targets, llvm-tools (llvm-size, llvm-nm).
set -euo pipefail
missing=()
command -v qemu-system-arm >/dev/null || missing+=(qemu-system-arm)
command -v gcc >/dev/null || missing+=(gcc libc6-dev)
command -v timeout >/dev/null || missing+=(coreutils)
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
installed_targets="$(rustup target list --installed)"
for t in thumbv7em-none-eabihf thumbv6m-none-eabi; do
  grep -qx "$t" <<<"$installed_targets" || rustup target add "$t"
done
tools="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
[ -x "$tools/llvm-size" ] || rustup component add llvm-tools
qemu-system-arm --version | head -n1
