#!/usr/bin/env bash
# Regenerates the firmware's expected reports (and, with --inputs, its inputs): a deliberate
# command, never run by CI (docs/firmware.md, "Inputs").
#
#   firmware/regen.sh            expected/<case>.report for every case of inputs/cases.txt,
#                                from a host run of the same core code: `firmware-sim report`
#                                for the int8 cases ($FIRMWARE_SIM, else built in the root
#                                workspace, target dir $FORMICA_TARGET or ../target), and
#                                fw-input report for the analytic models
#   firmware/regen.sh --inputs   first inputs/*.bin: small-r{0,5,11} and large-r{0,128} from
#                                formica-host's presets (`formica-host firmware-inputs`, built
#                                in the root workspace without default features, so without
#                                HiGHS, target dir $FORMICA_TARGET or ../target), bad-reward
#                                and bad-crc derived from small-r0, and the blob
#                                inputs/robot-w8a8.fmw copied from tests/golden/, and
#                                inputs/best-w8a8.fmw trained and exported (train --preset
#                                best --seed 1, export --act-bits 8)
# Always: inputs/bad-blob.fmw is robot-w8a8.fmw with bit 0 of byte 1000 flipped.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
host="$(rustc -vV | sed -n 's/^host: //p')"
bin="$CARGO_TARGET_DIR/$host/release"
cd "$here"
root_target="${FORMICA_TARGET:-$here/../target}"
if [ "${1:-}" = "--inputs" ]; then
  (cd .. && CARGO_TARGET_DIR="$root_target" cargo build --release --quiet -p formica-host \
    --no-default-features)
  fhost="$root_target/release/formica-host"
  "$fhost" firmware-inputs --preset small --seed 0 --index 0 --robot 0,5,11 --out-dir inputs
  "$fhost" firmware-inputs --preset large --seed 0 --index 0 --robot 0,128 --out-dir inputs
  cp ../tests/golden/robot-w8a8.fmw inputs/robot-w8a8.fmw
  best="$(mktemp -d)"
  "$fhost" train --preset best --seed 1 --out "$best/best.ckpt" >/dev/null
  "$fhost" export --model "$best/best.ckpt" --out inputs/best-w8a8.fmw --act-bits 8
  rm -rf "$best"
fi
cargo build --release --quiet -p formica-fw-tools --target "$host"
fsim="${FIRMWARE_SIM:-}"
if [ -z "$fsim" ]; then
  (cd .. && CARGO_TARGET_DIR="$root_target" cargo build --release --quiet -p firmware-sim)
  fsim="$root_target/release/firmware-sim"
fi
"$bin/fw-input" flip-byte inputs/robot-w8a8.fmw inputs/bad-blob.fmw 1000
"$bin/fw-input" set-reward inputs/small-r0.bin inputs/bad-reward.bin 7 -1
"$bin/fw-input" flip-byte inputs/small-r0.bin inputs/bad-crc.bin 100
mkdir -p expected
wfile() {
  if [ -f "inputs/$1.fmw" ]; then echo "inputs/$1.fmw"; else echo "../firmware-c/inputs/$1.fmw"; fi
}
grep -v '^#' inputs/cases.txt | while read -r case profile model input weights status measure image; do
  [ -n "$case" ] || continue
  cap=4096; [ "$profile" = small ] && cap=64
  got=0
  if [ "$model" = int8 ]; then
    "$fsim" report --weights "$(wfile "$weights")" --act-bits 8 --capacity "$cap" \
      "inputs/$input.bin" >"expected/$case.report" || got=$?
  else
    "$bin/fw-input" report --model "$model" --capacity "$cap" "inputs/$input.bin" \
      >"expected/$case.report" || got=$?
  fi
  [ "$got" = "$status" ] || { echo "regen: $case exits $got, cases.txt says $status" >&2; exit 1; }
  echo "expected/$case.report"
done
