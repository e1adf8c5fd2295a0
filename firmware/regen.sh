#!/usr/bin/env bash
# Regenerates the firmware's expected reports (and, with --best or --inputs, its inputs): a
# deliberate command, never run by CI (docs/firmware.md, "Inputs"; firmware/inputs/README.md).
#
#   firmware/regen.sh            expected/<case>.report for every case of inputs/cases.txt,
#                                from a host run of the same core code: `firmware-sim report`
#                                for the int8 cases ($FIRMWARE_SIM, else built in the root
#                                workspace, target dir $FORMICA_TARGET or ../target), and
#                                fw-input report for the analytic models. firmware-c/ci.sh,
#                                formica-c/check.sh and formica-c's tests read these reports.
#   firmware/regen.sh --best [CKPT]
#                                first inputs/best-w8a8.fmw, the default model's blob:
#                                `formica-host train --seed 1` (the default training, no other
#                                flag; or the checkpoint CKPT when given), then `export
#                                --act-bits 8`, and inputs/id-w8a8.fmw, formica-id over
#                                that model (`train --ids --ids-base … --seed 1`, `export
#                                --act-bits 8`); then every expected report as above. After a
#                                change of the default training this one command brings the
#                                blob and every report that depends on it up to date.
#   firmware/regen.sh --inputs [CKPT]
#                                --best, and before it inputs/*.bin: small-r{0,5,11} and
#                                large-r{0,128} from formica-host's presets (`formica-host
#                                firmware-inputs`), bad-reward and bad-crc derived from
#                                small-r0, and inputs/robot-w8a8.fmw copied from tests/golden/
# formica-host is built in the root workspace without default features (so without HiGHS),
# target dir $FORMICA_TARGET or ../target. It prints the blob's size and SHA-256.
# Always: inputs/bad-blob.fmw is robot-w8a8.fmw with bit 0 of byte 1000 flipped.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
host="$(rustc -vV | sed -n 's/^host: //p')"
bin="$CARGO_TARGET_DIR/$host/release"
ckpt="${2:+$(realpath "$2")}"
cd "$here"
root_target="${FORMICA_TARGET:-$here/../target}"
mode="${1:-}"
case "$mode" in
  ""|--best|--inputs) ;;
  *) echo "usage: firmware/regen.sh [--best | --inputs] [CKPT]" >&2; exit 2 ;;
esac
if [ -n "$mode" ]; then
  (cd .. && CARGO_TARGET_DIR="$root_target" cargo build --release --quiet -p formica-host \
    --no-default-features)
  fhost="$root_target/release/formica-host"
fi
if [ "$mode" = --inputs ]; then
  "$fhost" firmware-inputs --preset small --seed 0 --index 0 --robot 0,5,11 --out-dir inputs
  "$fhost" firmware-inputs --preset large --seed 0 --index 0 --robot 0,128 --out-dir inputs
  cp ../tests/golden/robot-w8a8.fmw inputs/robot-w8a8.fmw
fi
if [ -n "$mode" ]; then
  best="$(mktemp -d)"
  trap 'rm -rf "$best"' EXIT
  if [ -z "$ckpt" ]; then
    ckpt="$best/best.ckpt"
    "$fhost" train --seed 1 --out "$ckpt" >/dev/null
  fi
  "$fhost" export --model "$ckpt" --out inputs/best-w8a8.fmw --act-bits 8 >/dev/null
  # formica-id over the same anonymous model (train --ids --seed 1 without --ids-base trains
  # that model first: the same bytes)
  "$fhost" train --ids --ids-base "$ckpt" --seed 1 --out "$best/id.ckpt" >/dev/null
  "$fhost" export --model "$best/id.ckpt" --out inputs/id-w8a8.fmw --act-bits 8 >/dev/null
  for b in best id; do
    echo "inputs/$b-w8a8.fmw: $(wc -c <"inputs/$b-w8a8.fmw") B, sha256 $(sha256sum "inputs/$b-w8a8.fmw" | cut -d' ' -f1)"
  done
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
"$bin/fw-input" set-robot inputs/small-r0.bin inputs/small-r0-id16.bin 16
mkdir -p expected
wfile() {
  if [ -f "inputs/$1.fmw" ]; then echo "inputs/$1.fmw"; else echo "../firmware-c/inputs/$1.fmw"; fi
}
grep -v '^#' inputs/cases.txt | while read -r case profile model input weights status measure image; do
  [ -n "$case" ] || continue
  cap=4096; [ "$profile" = small ] && cap=64
  got=0
  if [ "${model%-id}" = int8 ]; then
    ids=(); [ "$model" = int8-id ] && ids=(--ids)
    "$fsim" report --weights "$(wfile "$weights")" --act-bits 8 --capacity "$cap" \
      ${ids[@]+"${ids[@]}"} "inputs/$input.bin" >"expected/$case.report" || got=$?
  else
    "$bin/fw-input" report --model "$model" --capacity "$cap" "inputs/$input.bin" \
      >"expected/$case.report" || got=$?
  fi
  [ "$got" = "$status" ] || { echo "regen: $case exits $got, cases.txt says $status" >&2; exit 1; }
  echo "expected/$case.report"
done
