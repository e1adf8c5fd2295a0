#!/usr/bin/env bash
# Runs the C firmware on QEMU with its weights flashed into their own sector and tasks fed over
# the UART (docs/integration.md, "The C firmware").
#   firmware-c/run.sh --weights FILE|none --tasks FILE [--machine netduinoplus2|microbit]
#                     [--elf ELF] [--count] [--raw OUT]
# --weights: the blob written at the weights sector (none: an erased sector, the fallback).
# --tasks: a task stream (frames, `fmc stream`), or one tasks message (FMFI), sent as one
# frame then END. Prints the payloads of the frames the robot sent (reports, status lines,
# `# ` measurement lines); with --count also `# insn_count interval N COUNT` per decision.
# Exit status: QEMU's (0: the robot exited after END), 124 timeout, 2 usage or build error.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
machine=netduinoplus2 weights="" tasks="" elf="" count=0 raw="" timeout_s="${FWC_TIMEOUT:-120}"
while [ $# -gt 0 ]; do
  case "$1" in
    --weights) weights="$2"; shift 2 ;;
    --tasks) tasks="$2"; shift 2 ;;
    --machine) machine="$2"; shift 2 ;;
    --elf) elf="$2"; shift 2 ;;
    --count) count=1; shift ;;
    --raw) raw="$2"; shift 2 ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "run.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[ -n "$weights" ] && [ -n "$tasks" ] || { echo "run.sh: --weights and --tasks are required" >&2; exit 2; }
case "$machine" in
  netduinoplus2) waddr=0x080E0000 ;;
  microbit) waddr=0x00038000 ;;
  *) echo "run.sh: unknown machine $machine" >&2; exit 2 ;;
esac
[ -n "$elf" ] || elf="$(bash "$here/build.sh" "$machine")" || exit 2
fmc="$target_dir/release/fmc"
if [ ! -x "$fmc" ] || [ -n "$(find "$root/formica-c/src" -newer "$fmc" -name '*.rs' | head -1)" ]; then
  cargo build --release --quiet --manifest-path "$root/Cargo.toml" -p formica-c --bin fmc >&2 || exit 2
fi
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
stream="$tasks"
if [ "$(head -c 4 "$tasks")" = FMFI ]; then
  stream="$work/stream.bin"
  "$fmc" stream "$stream" "tasks=$tasks" end || exit 2
fi
qemu=(qemu-system-arm -machine "$machine" -display none -monitor none
  -chardev "socket,id=uart,path=$work/uart.sock,server=on,wait=on" -serial chardev:uart
  -semihosting-config enable=on,target=native -kernel "$elf")
[ "$weights" != none ] && qemu+=(-device "loader,file=$weights,addr=$waddr")
log=""
if [ "$count" = 1 ]; then
  plugin="$target_dir/libinsn_count.so"
  src="$root/firmware/plugin/insn_count.c"
  if [ ! -f "$plugin" ] || [ "$src" -nt "$plugin" ]; then
    gcc -O2 -Wall -Wextra -Werror -shared -fPIC -o "$plugin" "$src" >&2 || exit 2
  fi
  addr() { arm-none-eabi-nm "$elf" | awk -v s="$1" '$3 == s { print "0x" $1 }'; }
  begin="$(addr marker_begin)" end="$(addr marker_end)"
  [ -n "$begin" ] && [ -n "$end" ] || { echo "run.sh: marker symbols not found" >&2; exit 2; }
  log="$work/plugin.log"
  qemu+=(-d plugin -D "$log" -plugin "$plugin,begin=$begin,end=$end")
fi
"$fmc" feed --socket "$work/uart.sock" --tasks "$stream" --out "$work/out.bin" &
feeder=$!
status=0
timeout "$timeout_s" "${qemu[@]}" </dev/null >"$work/qemu.out" 2>&1 || status=$?
wait "$feeder" || { [ "$status" = 0 ] && status=2; }
[ -f "$work/out.bin" ] && "$fmc" decode "$work/out.bin"
[ -n "$raw" ] && [ -f "$work/out.bin" ] && cp "$work/out.bin" "$raw"
echo "# elf $elf"
[ -n "$log" ] && sed -n 's/^insn_count /# insn_count /p' "$log"
[ -s "$work/qemu.out" ] && sed 's/^/# qemu: /' "$work/qemu.out"
exit "$status"
