#!/usr/bin/env bash
# Measures one image (docs/firmware.md, "Measurements"): builds and runs it with the
# instruction-count plugin (run.sh --count) and splits its ELF sections with llvm-size.
#
#   firmware/measure.sh [run.sh options]       e.g. --profile small --weights inputs/best-w8a8.fmw
#
# stdout: "key value" lines (bytes and instruction counts):
#   flash_code        .vector_table + .text
#   flash_rodata      .rodata (bin-edge tables, strings, formatting tables)
#   flash_data        initial values of .data (copied to RAM at reset)
#   flash_image       the image: the sum of the above
#   flash_weights     the weight blob written alone into the weights region (0 if none)
#   flash_total       flash_image + flash_weights
#   ram_data ram_bss ram_uninit ram_static   statics (.data, .bss, .uninit, their sum)
#   ram_scratch ram_choice ram_rx            size_of the core's Scratch<T> and Choice<T>, and
#                                            of the receive buffer (one frame: the task list)
#   stack_peak        painted-stack high-water mark at the end of the run (image output)
#   stack_peak_decide the same, read right after the last decision
#   ram_total         ram_static + stack_peak
#   ram_total_less_tasks  ram_total − ram_rx (the received task list left out, as firmware-c
#                     leaves out its caller's task list)
#   insns_<interval>  instructions per interval (model, validate, decide, h-checksum), the
#                     empty marker interval subtracted
# then the image's "# ready" line and its report lines prefixed with "report ". Exit status:
# the image's.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
tools="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
out="$(mktemp)"
status=0
"$here/run.sh" --count "$@" >"$out" || status=$?
elf="$(sed -n 's/^# elf //p' "$out")"
[ -n "$elf" ] || { cat "$out" >&2; rm -f "$out"; exit 2; }

sec() { "$tools/llvm-size" -A "$elf" | awk -v s="$1" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'; }
line() { awk -v k="# $1" 'index($0, k " ") == 1 { print $NF }' "$out"; }

vt=$(sec .vector_table) text=$(sec .text) rodata=$(sec .rodata) data=$(sec .data)
bss=$(sec .bss) uninit=$(sec .uninit)
weights=0
args=("$@")
for i in "${!args[@]}"; do
  if [ "${args[$i]}" = --weights ] && [ "${args[$((i + 1))]:-none}" != none ]; then
    weights=$(stat -c %s "${args[$((i + 1))]}")
  fi
done
code=$((vt + text))
image=$((code + rodata + data))
echo "flash_code $code"
echo "flash_rodata $rodata"
echo "flash_data $data"
echo "flash_image $image"
echo "flash_weights $weights"
echo "flash_total $((image + weights))"
echo "ram_data $data"
echo "ram_bss $bss"
echo "ram_uninit $uninit"
echo "ram_static $((data + bss + uninit))"
echo "ram_scratch $(line sizeof_scratch)"
echo "ram_choice $(line sizeof_choice)"
rx=$(line sizeof_rx)
echo "ram_rx $rx"
peak=$(line stack_peak_bytes)
echo "stack_peak $peak"
echo "stack_peak_decide $(line stack_peak_decide_bytes)"
echo "ram_total $((data + bss + uninit + peak))"
echo "ram_total_less_tasks $((data + bss + uninit + peak - rx))"
read -r -a labels <<<"$(sed -n 's/^# intervals //p' "$out")"
overhead=$(awk '$1 == "#" && $2 == "insn_count" && $3 == "interval" && $4 == 0 { print $5 }' "$out")
for i in "${!labels[@]}"; do
  [ "$i" = 0 ] && continue
  n=$(awk -v i="$i" '$1 == "#" && $2 == "insn_count" && $3 == "interval" && $4 == i { print $5 }' "$out")
  [ -n "$n" ] && echo "insns_${labels[$i]} $((n - overhead))"
done
grep '^# ready ' "$out" || true
grep -v '^#' "$out" | sed 's/^/report /'
rm -f "$out"
exit "$status"
