#!/usr/bin/env bash
# The Cortex-M4 budget of every training seed's blob (issue 14: "≤ 1 M instructions per
# decision at T = 64, ≤ 64 KiB flash, ≤ 16 KiB RAM"; docs/firmware.md, "Budget per training
# seed"): each `seed-S.ckpt` of a folder (`formica-host train --seed S --out DIR/seed-S.ckpt`,
# or `formica-host seeds --out-dir DIR`) is exported with 8- and 16-bit activations into the
# same folder (`seed-S-w8a8.fmw`, `seed-S-w8a16.fmw`; existing blobs are kept), and each blob
# is measured on the small profile's image (`measure.sh`; the 16-bit blobs on the `int16` test
# build) with two T = 64 inputs, small-r0 and small-r5; each report the image sends is
# compared with `firmware-sim report` of the same blob and input.
#
#   firmware/seeds-budget.sh DIR
#
# formica-host and firmware-sim are built in the root workspace without default features,
# target dir $FORMICA_TARGET or ../target. stdout: a markdown table, one row per (seed, activation
# width), then `budget: N of M blobs meet all three on both inputs`. Exit 0 whether or not
# they do (a benchmark, not a test).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
dir="$(realpath "${1:?usage: seeds-budget.sh DIR}")"
root_target="${FORMICA_TARGET:-$here/../target}"
(cd "$here/.." && CARGO_TARGET_DIR="$root_target" cargo build --release --quiet -p formica-host \
  -p firmware-sim --no-default-features)
fhost="$root_target/release/formica-host"
fsim="$root_target/release/firmware-sim"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
shopt -s nullglob
ckpts=("$dir"/seed-*.ckpt)
[ ${#ckpts[@]} -gt 0 ] || { echo "seeds-budget.sh: no seed-*.ckpt in $dir" >&2; exit 2; }
# key FILE NAME: one value of measure.sh's output
key() { awk -v k="$2" '$1 == k { print $2 }' "$1"; }
echo "| seed | activations | blob | decide, small-r0 | decide, small-r5 | flash: image | flash: image + weights | RAM total | all three | reports = firmware-sim |"
echo "|---|---|---:|---:|---:|---:|---:|---:|---|---|"
ok=0 total=0
for ckpt in "${ckpts[@]}"; do
  seed="$(basename "$ckpt" .ckpt)"
  seed="${seed#seed-}"
  for bits in 8 16; do
    blob="$dir/seed-$seed-w8a$bits.fmw"
    [ -f "$blob" ] || "$fhost" export --model "$ckpt" --out "$blob" --act-bits "$bits" >/dev/null
    model=int8
    [ "$bits" = 16 ] && model=int16
    same=yes
    for input in r0 r5; do
      "$here/measure.sh" --profile small --model "$model" --weights "$blob" \
        --input "$here/inputs/small-$input.bin" >"$work/$input" 2>/dev/null ||
        echo "seeds-budget.sh: seed $seed, $bits-bit, small-$input: image exit status $?" >&2
      grep -q '^# ready model formica-w8a[0-9]* weights ok$' "$work/$input" ||
        echo "seeds-budget.sh: seed $seed, $bits-bit: the image did not take the blob" >&2
      "$fsim" report --weights "$blob" --act-bits "$bits" --capacity 64 \
        "$here/inputs/small-$input.bin" >"$work/$input.sim" 2>/dev/null || true
      sed -n 's/^report //p' "$work/$input" | cmp -s - "$work/$input.sim" || same=no
    done
    d0="$(key "$work/r0" insns_decide)" d5="$(key "$work/r5" insns_decide)"
    fi="$(key "$work/r0" flash_image)" ft="$(key "$work/r0" flash_total)"
    ram="$(key "$work/r0" ram_total)" ram5="$(key "$work/r5" ram_total)"
    [ "$ram5" -gt "$ram" ] && ram="$ram5"
    pass=yes
    [ "${d0:-0}" -le 1000000 ] && [ "${d5:-0}" -le 1000000 ] && [ -n "$d0" ] && [ -n "$d5" ] || pass=no
    [ "$fi" -le 65536 ] && [ "$ram" -le 16384 ] || pass=no
    total=$((total + 1))
    [ "$pass" = yes ] && ok=$((ok + 1))
    [ "$pass" = no ] && pass="**no**"
    echo "| $seed | $bits-bit | $(wc -c <"$blob") B | $d0 | $d5 | $fi B | $ft B | $ram B | $pass | $same |"
  done
done
echo "budget: $ok of $total blobs meet all three on both inputs"
