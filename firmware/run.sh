#!/usr/bin/env bash
# Builds the firmware image and runs it on QEMU's mps2-an386 (Cortex-M4F) with semihosting
# (docs/firmware.md, "Running").
#
#   firmware/run.sh [--profile big|small] [--input FILE] [--model amf-paper|amf-noshift|greedy|int8]
#                   [--weights FILE] [--count] [--pcs FILE [--pcs-interval N]] [--save FILE]
#                   [--timeout SECONDS] [--selftest panic|fault|deal]
#
# stdout: the image's output (the report, then its "# " measurement lines), then
# "# elf PATH" (a copy of the image, kept per profile/model/input) and, with --count, the
# instruction counts of the TCG plugin as "# insn_count interval N COUNT" lines.
# --pcs FILE (implies --count) writes per-address instruction counts of the intervals to FILE
# (firmware/profile.sh sums them per function), --pcs-interval N only those of interval N
# (0 markers, 1 model, 2 validate, 3 decide, 4 h-checksum). --save FILE also writes that
# output to FILE. Build logs go to stderr.
# Exit status: the image's (0 decided, 1 typed error/panic/fault), 124 on timeout,
# 2 for a usage or build error.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
profile=big input="$here/inputs/small-r0.bin" model=amf-paper weights="" count=0 save="" pcs="" pcs_only=""
timeout_s=60 selftest=""
usage() { sed -n '2,14p' "${BASH_SOURCE[0]}" >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) profile="$2"; shift 2 ;;
    --input) input="$(realpath "$2")"; shift 2 ;;
    --model) model="$2"; shift 2 ;;
    --weights) weights="$(realpath "$2")"; shift 2 ;;
    --count) count=1; shift ;;
    --pcs) count=1; pcs="$(realpath -m "$2")"; shift 2 ;;
    --pcs-interval) pcs_only="$2"; shift 2 ;;
    --save) save="$2"; shift 2 ;;
    --timeout) timeout_s="$2"; shift 2 ;;
    --selftest) selftest="$2"; shift 2 ;;
    *) usage ;;
  esac
done
features=()
case "$profile" in big) ;; small) features+=(small) ;; *) usage ;; esac
case "$model" in
  amf-paper) ;; amf-noshift) features+=(amf-noshift) ;; greedy) features+=(greedy) ;;
  int8) features+=(int8) ;; *) usage ;;
esac
case "$selftest" in '') ;; panic|fault|deal) features+=("selftest-$selftest") ;; *) usage ;; esac
[ -f "$input" ] || { echo "run.sh: no input $input" >&2; exit 2; }
[ "$model" != int8 ] || [ -n "$weights" ] || { echo "run.sh: --model int8 needs --weights" >&2; exit 2; }

target_dir="${CARGO_TARGET_DIR:-$here/target}"
export CARGO_TARGET_DIR="$target_dir"
feat_arg=()
[ ${#features[@]} -gt 0 ] && feat_arg=(--features "$(IFS=,; echo "${features[*]}")")
(cd "$here" && FW_INPUT="$input" FW_WEIGHTS="$weights" \
  cargo build --release --quiet ${feat_arg[@]+"${feat_arg[@]}"}) >&2 || exit 2

elf_dir="$target_dir/fw-images"
mkdir -p "$elf_dir"
wname=""; [ -n "$weights" ] && wname="-$(basename "$weights" .fmw)"
elf="$elf_dir/$profile-$model$wname-$(basename "$input" .bin)${selftest:+-selftest-$selftest}.elf"
cp "$target_dir/thumbv7em-none-eabihf/release/formica-firmware" "$elf"

qemu=(qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic
      -semihosting-config enable=on,target=native -kernel "$elf")
log=""
if [ "$count" = 1 ]; then
  plugin="$target_dir/libinsn_count.so"
  src="$here/plugin/insn_count.c"
  if [ ! -f "$plugin" ] || [ "$src" -nt "$plugin" ] || [ "$here/plugin/qemu-plugin-api.h" -nt "$plugin" ]; then
    gcc -O2 -Wall -Wextra -Werror -shared -fPIC -o "$plugin" "$src" >&2 || exit 2
  fi
  nm="$(ls "$(rustc --print sysroot)"/lib/rustlib/*/bin/llvm-nm | head -n1)"
  addr() { "$nm" -C "$elf" | awk -v s="formica_firmware::markers::$1::" 'index($3, s) == 1 { print "0x" $1 }'; }
  begin="$(addr begin)" end="$(addr end)"
  [ -n "$begin" ] && [ -n "$end" ] || { echo "run.sh: marker symbols not found" >&2; exit 2; }
  log="$(mktemp)"
  qemu+=(-d plugin -D "$log" -plugin "$plugin,begin=$begin,end=$end${pcs:+,profile=$pcs}${pcs_only:+,only=$pcs_only}")
fi

out="$(mktemp)"
status=0
timeout "$timeout_s" "${qemu[@]}" </dev/null >"$out" || status=$?
echo "# elf $elf" >>"$out"
if [ -n "$log" ]; then
  sed -n 's/^insn_count /# insn_count /p' "$log" >>"$out"
  rm -f "$log"
fi
cat "$out"
[ -n "$save" ] && cp "$out" "$save"
rm -f "$out"
exit "$status"
