#!/usr/bin/env bash
# Where an image spends its instructions (docs/firmware.md, "Profiling"): runs it with the
# instruction-count plugin in profile mode (run.sh --pcs) and sums the per-address counts of
# the measured intervals per function of the ELF (llvm-nm symbol ranges).
#
#   firmware/profile.sh [--top N] [--interval N] [run.sh options]   e.g. --profile small --model int8
#                                                     --weights inputs/robot-w8a8.fmw
#
# stdout: "COUNT SHARE% FUNCTION" lines, largest first, then "total COUNT". The counts cover
# every interval (markers, model, validate, decide, h-checksum), or with --interval N only
# interval N (3: decide).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
top=25
only=()
while [ $# -gt 0 ]; do
  case "$1" in
    --top) top="$2"; shift 2 ;;
    --interval) only=(--pcs-interval "$2"); shift 2 ;;
    *) break ;;
  esac
done
tools="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
pcs="$(mktemp)" out="$(mktemp)"
trap 'rm -f "$pcs" "$out"' EXIT
"$here/run.sh" --pcs "$pcs" ${only[@]+"${only[@]}"} "$@" >"$out" || true
elf="$(sed -n 's/^# elf //p' "$out")"
[ -n "$elf" ] || { cat "$out" >&2; exit 2; }
"$tools/llvm-nm" -C -S -n --defined-only "$elf" | awk '$3 ~ /^[tTwW]$/' >"$out.syms"
awk -v top="$top" '
  function hex(s,   i, c, v) { v = 0; sub(/^0x/, "", s); s = tolower(s)
    for (i = 1; i <= length(s); i++) { c = index("0123456789abcdef", substr(s, i, 1)); v = v * 16 + c - 1 }
    return v }
  FNR == NR { start[NR] = hex($1); len[NR] = hex($2); $1 = $2 = $3 = "";
              name[NR] = substr($0, 4); n = NR; next }
  { pc = hex($1); lo = 1; hi = n; f = 0
    while (lo <= hi) { mid = int((lo + hi) / 2); if (start[mid] <= pc) { f = mid; lo = mid + 1 } else hi = mid - 1 }
    key = (f && pc < start[f] + len[f]) ? name[f] : sprintf("?%x", pc)
    sum[key] += $2; total += $2 }
  END { for (k in sum) printf "%d %.1f%% %s\n", sum[k], 100 * sum[k] / total, k | "sort -rn | head -n " top
        close("sort -rn | head -n " top); print "total " total }
' "$out.syms" "$pcs"
rm -f "$out.syms"
