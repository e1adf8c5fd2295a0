#!/usr/bin/env bash
# Instructions per decision on this host, counted by callgrind (docs/quantization.md, "Memory
# and speed"): one robot's whole `decide` (firmware-sim bench's marker function) for the best
# model's blobs with both rules, 8- and 16-bit activations, with and without the activation
# cache, next to the f32 baseline (the core's float model with the same rule) measured in the
# same run.
#
#   firmware-sim/callgrind.sh [--large] [CKPT]   (--large: also T = 4096, about 20 s a count)
#
# It trains the default model (train --seed 1, as firmware/regen.sh), or takes the checkpoint
# CKPT, and exports it four times: its own rule ("best") and the quantile rule (--rule-level
# 0.7 --rule-shift 1.6), --act-bits 8 and 16. Needs valgrind (apt-get install valgrind).
# Counts are deterministic for a given build: the scenario is evaluation seed 1, scenario 0,
# robot 0.
#
# stdout: a markdown table, one row per (scale, rule, model), each count with its ratio to the
# f32 baseline's count of the same scale, rule and cache setting, and whether it meets the
# issue's ≤ 1 M at T = 64.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
scales="small"
[ "${1:-}" = "--large" ] && { scales="small large"; shift; }
ckpt="${1:+$(realpath "$1")}"
command -v valgrind >/dev/null || { echo "callgrind.sh: valgrind is not installed" >&2; exit 2; }
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" -p formica-host -p firmware-sim \
  --no-default-features
fhost="$CARGO_TARGET_DIR/release/formica-host"
fsim="$CARGO_TARGET_DIR/release/firmware-sim"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

if [ -n "$ckpt" ]; then
  cp "$ckpt" "$work/best.ckpt"
else
  "$fhost" train --seed 1 --out "$work/best.ckpt" >/dev/null
fi
for bits in 8 16; do
  "$fhost" export --model "$work/best.ckpt" --out "$work/best-$bits.fmw" --act-bits "$bits" >/dev/null
  "$fhost" export --model "$work/best.ckpt" --out "$work/quantile-$bits.fmw" --act-bits "$bits" \
    --rule-level 0.7 --rule-shift 1.6 >/dev/null
done

# count SCALE BLOB IMPL CACHE(0|1): the marker's instructions
count() {
  local out="$work/cg.out" flag=()
  [ "$4" = 1 ] && flag=(--cache)
  valgrind --tool=callgrind --callgrind-out-file="$out" --toggle-collect='*decision_marker*' \
    "$fsim" bench --weights "$work/$2.fmw" --model "$work/best.ckpt" --scale "$1" --impl "$3" \
    "${flag[@]}" >/dev/null 2>&1
  # (awk reads to the end: an early exit would fail the pipe under pipefail)
  callgrind_annotate "$out" 2>/dev/null | awk '/PROGRAM TOTALS/ && !n++ { gsub(",", "", $1); print $1 }'
}

echo "| T | rule | model | with the cache | ratio to f32 | ≤ 1 M | streamed (no cache) | ratio to f32 |"
echo "|---|---|---|---|---|---|---|---|"
for scale in $scales; do
  t=64
  [ "$scale" = large ] && t=4096
  for rule in best quantile; do
    base_c=$(count "$scale" "$rule-16" f32 1)
    base_s=$(count "$scale" "$rule-16" f32 0)
    for model in f32 w8a16 w8a8; do
      case $model in
        f32) c=$base_c s=$base_s ;;
        w8a16) c=$(count "$scale" "$rule-16" int8 1) s=$(count "$scale" "$rule-16" int8 0) ;;
        w8a8) c=$(count "$scale" "$rule-8" int8 1) s=$(count "$scale" "$rule-8" int8 0) ;;
      esac
      meets="–"
      [ "$t" = 64 ] && { [ "$c" -le 1000000 ] && meets=yes || meets=no; }
      awk -v t="$t" -v r="$rule" -v m="$model" -v c="$c" -v bc="$base_c" -v s="$s" \
        -v bs="$base_s" -v ok="$meets" 'BEGIN {
          printf "| %s | %s | %s | %d | %.3f | %s | %d | %.3f |\n", t, r, m, c, c / bc, ok, s, s / bs }'
    done
  done
done
