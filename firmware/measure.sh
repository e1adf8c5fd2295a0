#!/usr/bin/env bash
# Measures one image (docs/firmware.md, "Measurements"): builds and runs it with the
# instruction-count plugin (run.sh --count) and splits its ELF sections with llvm-size.
#
#   firmware/measure.sh [run.sh options]       e.g. --profile small --input inputs/small-r0.bin
#
# stdout: "key value" lines (bytes and instruction counts):
#   flash_code        .vector_table + .text
#   flash_tasks       the embedded task list (symbol input::TASKS, in .rodata)
#   flash_weights     the embedded weight blob (symbol model::WEIGHTS, in .rodata; 0 if none)
#   flash_rodata      the rest of .rodata (bin-edge tables, strings, formatting tables)
#   flash_data        initial values of .data (copied to RAM at reset)
#   flash_total       sum of the above
#   ram_data ram_bss ram_uninit ram_static   statics (.data, .bss, .uninit, their sum)
#   ram_scratch ram_choice                   size_of the core's Scratch<T> and Choice<T>
#   stack_peak        painted-stack high-water mark at the end of the run (image output)
#   stack_peak_decide the same, read right after the decision
#   ram_total         ram_static + stack_peak
#   insns_<interval>  instructions per interval (model, validate, decide, h-checksum), the
#                     empty marker interval subtracted
# then the run's report lines prefixed with "report ". Exit status: the image's.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
tools="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
out="$(mktemp)"
status=0
"$here/run.sh" --count "$@" >"$out" || status=$?
elf="$(sed -n 's/^# elf //p' "$out")"
[ -n "$elf" ] || { cat "$out" >&2; rm -f "$out"; exit 2; }

sec() { "$tools/llvm-size" -A "$elf" | awk -v s="$1" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'; }
sym() {
  local hex
  hex=$("$tools/llvm-nm" -C -S "$elf" | awk -v s="formica_firmware::$1::" 'index($4, s) == 1 { print $2; exit }')
  echo $((16#${hex:-0}))
}
line() { awk -v k="# $1" 'index($0, k " ") == 1 { print $NF }' "$out"; }

vt=$(sec .vector_table) text=$(sec .text) rodata=$(sec .rodata) data=$(sec .data)
bss=$(sec .bss) uninit=$(sec .uninit)
tasks=$(sym input::TASKS) weights=$(sym model::WEIGHTS)
code=$((vt + text))
rest=$((rodata - tasks - weights))
echo "flash_code $code"
echo "flash_tasks $tasks"
echo "flash_weights $weights"
echo "flash_rodata $rest"
echo "flash_data $data"
echo "flash_total $((code + rodata + data))"
echo "ram_data $data"
echo "ram_bss $bss"
echo "ram_uninit $uninit"
echo "ram_static $((data + bss + uninit))"
echo "ram_scratch $(line sizeof_scratch)"
echo "ram_choice $(line sizeof_choice)"
peak=$(line stack_peak_bytes)
echo "stack_peak $peak"
echo "stack_peak_decide $(line stack_peak_decide_bytes)"
echo "ram_total $((data + bss + uninit + peak))"
read -r -a labels <<<"$(sed -n 's/^# intervals //p' "$out")"
overhead=$(awk '$1 == "#" && $2 == "insn_count" && $3 == "interval" && $4 == 0 { print $5 }' "$out")
for i in "${!labels[@]}"; do
  [ "$i" = 0 ] && continue
  n=$(awk -v i="$i" '$1 == "#" && $2 == "insn_count" && $3 == "interval" && $4 == i { print $5 }' "$out")
  [ -n "$n" ] && echo "insns_${labels[$i]} $((n - overhead))"
done
grep -v '^#' "$out" | sed 's/^/report /'
rm -f "$out"
exit "$status"
