#!/usr/bin/env bash
# Builds the firmware image of a profile and runs it on QEMU's mps2-an386 (Cortex-M4F): the
# weight blob written alone into the image's weights region, the tasks fed as frames over
# UART0 (docs/firmware.md, "Running").
#
#   firmware/run.sh [--profile big|small] [--weights FILE|none] [--input FILE | --tasks FILE]
#                   [--model amf-paper|int8|int16|int8-id|id-deal|amf-noshift|greedy] [--count]
#                   [--pcs FILE [--pcs-interval N]] [--save FILE] [--timeout SECONDS]
#                   [--selftest panic|fault|deal]
#
# --weights: the blob QEMU's `-device loader` writes at the ELF's _weights_start (default
# none: an empty region, the fallback). --input: one tasks message (FMFI, default
# inputs/small-r0.bin), sent as one frame then END; --tasks: a task stream (`fmc stream`).
# --model picks the build: amf-paper and int8 are the same image (the weights decide), and
# amf-noshift and greedy are test builds whose fallback is that rule; int16 is the test build
# whose learned model takes 16-bit activations (blobs exported with --act-bits 16); int8-id
# (small profile only) is the build whose learned model is formica-id (feature ids: an ID
# blob from `train --ids`, the input's robot index as the robot's ID); id-deal is the same
# image, named for its fallback (no weights: id-deal decides).
# stdout: the payloads of the frames the robot sent (`fmc decode`: info, report and status
# frames), its semihosting output (the `# ` measurement lines), "# elf PATH" (the image, kept
# per profile and build) and, with --count, the TCG plugin's "# insn_count interval N COUNT"
# lines. --pcs FILE (implies --count) writes per-address instruction counts of the intervals
# to FILE (firmware/profile.sh sums them per function), --pcs-interval N only those of
# interval N (0 markers, 1 model, then per tasks message validate, decide, h-checksum).
# --save FILE also writes that output to FILE. Build logs go to stderr.
# Exit status: the image's (0 after the END frame, 1 panic or fault), 124 on timeout, 2 for a
# usage or build error.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
profile=big input="$here/inputs/small-r0.bin" tasks="" model=amf-paper weights=none count=0
save="" pcs="" pcs_only="" timeout_s=60 selftest=""
usage() { sed -n '2,25p' "${BASH_SOURCE[0]}" >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) profile="$2"; shift 2 ;;
    --input) input="$(realpath "$2")"; shift 2 ;;
    --tasks) tasks="$(realpath "$2")"; shift 2 ;;
    --model) model="$2"; shift 2 ;;
    --weights) weights="$2"; [ "$weights" = none ] || weights="$(realpath "$2")"; shift 2 ;;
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
build=""
case "$model" in
  amf-paper|int8) ;; amf-noshift|greedy) features+=("$model"); build="-$model" ;;
  int16) features+=(act16); build="-act16" ;;
  int8-id|id-deal) [ "$profile" = small ] || usage; features+=(ids); build="-ids" ;; *) usage ;;
esac
case "$selftest" in '') ;; panic|fault|deal) features+=("selftest-$selftest") ;; *) usage ;; esac
[ -n "$tasks" ] || [ -f "$input" ] || { echo "run.sh: no input $input" >&2; exit 2; }
[ "$weights" = none ] || [ -f "$weights" ] || { echo "run.sh: no weights $weights" >&2; exit 2; }

target_dir="${CARGO_TARGET_DIR:-$here/target}"
export CARGO_TARGET_DIR="$target_dir"
feat_arg=()
[ ${#features[@]} -gt 0 ] && feat_arg=(--features "$(IFS=,; echo "${features[*]}")")
(cd "$here" && cargo build --release --quiet ${feat_arg[@]+"${feat_arg[@]}"}) >&2 || exit 2
# fmc (formica-c's host tool, root workspace): task streams, the UART feeder, frame decoding
fmc="$target_dir/release/fmc"
if [ ! -x "$fmc" ] || [ -n "$(find "$root/formica-c/src" "$root/formica-core/src" -newer "$fmc" -name '*.rs' | head -1)" ]; then
  (cd "$root" && cargo build --release --quiet -p formica-c --bin fmc) >&2 || exit 2
fi

elf_dir="$target_dir/fw-images"
mkdir -p "$elf_dir"
elf="$elf_dir/$profile$build${selftest:+-selftest-$selftest}.elf"
cp "$target_dir/thumbv7em-none-eabihf/release/formica-firmware" "$elf"
nm="$(ls "$(rustc --print sysroot)"/lib/rustlib/*/bin/llvm-nm | head -n1)"
sym() { "$nm" -C "$elf" | awk -v s="$1" '$3 == s { print "0x" $1 }'; }
waddr="$(sym _weights_start)"
[ -n "$waddr" ] || { echo "run.sh: no _weights_start in $elf" >&2; exit 2; }

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
stream="$tasks"
if [ -z "$stream" ]; then
  stream="$work/stream.bin"
  "$fmc" stream "$stream" "tasks=$input" end || exit 2
fi
qemu=(qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -display none -monitor none
      -chardev "socket,id=uart,path=$work/uart.sock,server=on,wait=on" -serial chardev:uart
      -semihosting-config enable=on,target=native -kernel "$elf")
[ "$weights" != none ] && qemu+=(-device "loader,file=$weights,addr=$waddr")
log=""
if [ "$count" = 1 ]; then
  plugin="$target_dir/libinsn_count.so"
  src="$here/plugin/insn_count.c"
  if [ ! -f "$plugin" ] || [ "$src" -nt "$plugin" ] || [ "$here/plugin/qemu-plugin-api.h" -nt "$plugin" ]; then
    gcc -O2 -Wall -Wextra -Werror -shared -fPIC -o "$plugin" "$src" >&2 || exit 2
  fi
  addr() { "$nm" -C "$elf" | awk -v s="formica_firmware::markers::$1::" 'index($3, s) == 1 { print "0x" $1 }'; }
  begin="$(addr begin)" end="$(addr end)"
  [ -n "$begin" ] && [ -n "$end" ] || { echo "run.sh: marker symbols not found" >&2; exit 2; }
  log="$work/plugin.log"
  qemu+=(-d plugin -D "$log" -plugin "$plugin,begin=$begin,end=$end${pcs:+,profile=$pcs}${pcs_only:+,only=$pcs_only}")
fi

"$fmc" feed --socket "$work/uart.sock" --tasks "$stream" --out "$work/uart.out" 2>"$work/feed.err" &
feeder=$!
status=0
timeout "$timeout_s" "${qemu[@]}" </dev/null >"$work/qemu.out" 2>"$work/qemu.err" || status=$?
fed=0
wait "$feeder" || fed=$?
out="$work/out"
: >"$out"
[ -f "$work/uart.out" ] && "$fmc" decode "$work/uart.out" >>"$out"
cat "$work/qemu.out" >>"$out"
echo "# elf $elf" >>"$out"
[ -n "$log" ] && [ -f "$log" ] && sed -n 's/^insn_count /# insn_count /p' "$log" >>"$out"
cat "$out"
[ -n "$save" ] && cp "$out" "$save"
if [ "$status" = 0 ] && [ "$fed" != 0 ]; then
  echo "run.sh: the UART feeder failed" >&2; cat "$work/feed.err" >&2; status=2
fi
[ -s "$work/qemu.err" ] && sed 's/^/qemu: /' "$work/qemu.err" >&2
exit "$status"
