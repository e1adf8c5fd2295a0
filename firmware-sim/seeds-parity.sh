#!/usr/bin/env bash
# int8 parity of every training seed's blob (issue 14's "every seed keeps the parity of issue 4":
# decision agreement ≥ 99.5 %, objective within 0.5 %): each `seed-S.ckpt` of a folder written
# by `formica-host seeds --out-dir DIR` is exported with 8- and 16-bit activations and compared
# with its float model by `firmware-sim` on evaluation scenarios never used for a choice.
#
#   firmware-sim/seeds-parity.sh DIR [SMALL_SCENARIOS [LARGE_SCENARIOS]]     (defaults 100 and 2)
#
# Small: evaluation seed 777; large: evaluation seed 778 (the seed sweep's). stdout: a markdown
# table, one row per (seed, activation width), and a last line `parity: N of M blobs meet both
# bounds at both scales`. Exit 0 whether or not they do (it is a benchmark, not a test).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dir="${1:?usage: seeds-parity.sh DIR [SMALL_SCENARIOS [LARGE_SCENARIOS]]}"
small="${2:-100}"
large="${3:-2}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release --quiet --manifest-path "$root/Cargo.toml" -p formica-host -p firmware-sim
fhost="$CARGO_TARGET_DIR/release/formica-host"
fsim="$CARGO_TARGET_DIR/release/firmware-sim"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
shopt -s nullglob
ckpts=("$dir"/seed-*.ckpt)
[ ${#ckpts[@]} -gt 0 ] || { echo "seeds-parity.sh: no seed-*.ckpt in $dir" >&2; exit 2; }

# field JSON NAME: one number of a firmware-sim JSON report
field() { sed -n "s/^  \"$2\": \([^,]*\),\{0,1\}$/\1/p" "$1" | head -n 1; }

echo "| seed | activations | small: agreement, objective diff | large: agreement, objective diff | both bounds |"
echo "|---|---|---|---|---|"
ok=0 total=0
for ckpt in "${ckpts[@]}"; do
  seed="$(basename "$ckpt" .ckpt)"
  seed="${seed#seed-}"
  for bits in 8 16; do
    blob="$work/seed-$seed-w8a$bits.fmw"
    "$fhost" export --model "$ckpt" --out "$blob" --act-bits "$bits" >/dev/null
    row="| $seed | $bits-bit |"
    pass=1
    for scale in small large; do
      n=$small eval_seed=777
      [ "$scale" = large ] && n=$large eval_seed=778
      json="$work/$scale.json"
      "$fsim" --weights "$blob" --model "$ckpt" --scale "$scale" --scenarios "$n" \
        --seed "$eval_seed" --json "$json" >/dev/null
      agree="$(field "$json" decision_agreement)"
      diff="$(field "$json" objective_rel_diff)"
      row="$row $(awk -v a="$agree" -v d="$diff" 'BEGIN { printf "%.3f %%, %.3f %%", 100 * a, 100 * d }') |"
      awk -v a="$agree" -v d="$diff" 'BEGIN { exit !(a >= 0.995 && d <= 0.005) }' || pass=0
    done
    total=$((total + 1))
    if [ "$pass" = 1 ]; then ok=$((ok + 1)); row="$row yes |"; else row="$row **no** |"; fi
    echo "$row"
  done
done
echo "parity: $ok of $total blobs meet both bounds at both scales"
