#!/usr/bin/env bash
# The C firmware's CI (called by test.sh; docs/integration.md, "The C firmware"):
#   setup; ONE image per machine (netduinoplus2: STM32F405, Cortex-M4F, T <= 4096; microbit:
#   nRF51822, Cortex-M0, T <= 64) and the STM32F405's `ids` image (netduinoplus2-ids:
#   formica_decide_id, T <= 64), none with a `core::panicking` symbol; every case of
#   cases.txt on each of its machines: weights flashed into their own sector, the task
#   stream fed over the UART; the robot's output (less `# ` lines) must equal the host's run
#   of the same loop through the same C entry points (`fmc host`) byte for byte, and its first
#   report the committed firmware-sim/fw-input report; fallback cases must say so. One line
#   per case: `# case NAME machine M tasks T stack BYTES ram BYTES` (the decision's painted
#   stack; arena + scratch for T + that stack), then the budgets at T = 64 on the M4 and the
#   instruction counts per decision (QEMU plugin). Ends with "firmware-c: N passed, M failed".
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
passed=0 failed=0
ok() { passed=$((passed + 1)); echo "ok   $*"; }
bad() { failed=$((failed + 1)); echo "FAIL $*"; }
step() { echo "== firmware-c: $*"; }
t0=$SECONDS
step setup
bash "$here/setup.sh" >/dev/null && bash "$root/firmware/setup.sh" >/dev/null ||
  { echo "FAIL setup"; echo "firmware-c: 0 passed, 1 failed"; exit 1; }
cargo build --release --quiet --manifest-path "$root/Cargo.toml" -p formica-c --bin fmc ||
  { echo "FAIL fmc"; echo "firmware-c: 0 passed, 1 failed"; exit 1; }
fmc="$CARGO_TARGET_DIR/release/fmc"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

step "images"
declare -A cap=([netduinoplus2]=4096 [microbit]=64 [netduinoplus2-ids]=64)
for m in netduinoplus2 microbit netduinoplus2-ids; do
  if bash "$here/build.sh" "$m" >"$work/$m.build" 2>&1; then
    ok "$m: firmware-c/build/$m.elf"
  else
    bad "$m: build"; tail -20 "$work/$m.build"; continue
  fi
  elf="$here/build/$m.elf"
  if arm-none-eabi-nm -C "$elf" | grep -q 'core::panicking'; then
    bad "$m: the linked image holds core::panicking symbols"
    arm-none-eabi-nm -C "$elf" | grep 'core::panicking' | head -5
  else
    ok "$m: no core::panicking symbol in the linked image (nm)"
  fi
  arm-none-eabi-size -A "$elf" | awk -v m="$m" '
    $1 == ".text" { t = $2 } $1 == ".ARM.exidx" { x = $2 } $1 == ".data" { d = $2 } $1 == ".bss" { b = $2 }
    END { printf "# image %s flash %d text %d data %d bss %d\n", m, t + x + d, t, d, b }'
done

wfile() {
  case "$1" in
    none) echo none ;;
    *) if [ -f "$here/inputs/$1.fmw" ]; then echo "$here/inputs/$1.fmw"; else echo "$root/firmware/inputs/$1.fmw"; fi ;;
  esac
}

step "cases (cases.txt)"
while read -r case machines weights sim items; do
  case "$case" in ''|'#'*) continue ;; esac
  stream="$work/$case.stream"
  args=()
  for it in $items; do
    k="${it%%=*}" v="${it#*=}"
    case "$k" in
      tasks|tasks-badcrc) args+=("$k=$root/firmware/inputs/$v.bin") ;;
      nan) args+=("nan=$root/firmware/inputs/${v%%:*}.bin:${v#*:}") ;;
      *) args+=("$it") ;;
    esac
  done
  "$fmc" stream "$stream" "${args[@]}" end || { bad "$case: stream"; continue; }
  w="$(wfile "$weights")"
  ms="netduinoplus2 microbit"; [ "$machines" != both ] && ms="$machines"
  for m in $ms; do
    out="$work/$case.$m.out"
    st=0
    ids=(); fallback_model=amf-paper
    [ "${m%-ids}" != "$m" ] && ids=(--ids) fallback_model=id-deal
    "$here/run.sh" --machine "${m%-ids}" --elf "$here/build/$m.elf" --weights "$w" --tasks "$stream" \
      >"$out" 2>"$out.err" || st=$?
    "$fmc" host --weights "$([ "$w" = none ] && echo - || echo "$w")" --tasks "$stream" \
      --capacity "${cap[$m]}" "${ids[@]}" >"$work/$case.$m.host" 2>"$out.herr" || st=99
    grep -v '^#' "$out" >"$work/$case.$m.image"
    if [ "$st" = 0 ] && cmp -s "$work/$case.$m.image" "$work/$case.$m.host"; then
      ok "$case on $m: the robot's output = the host's run of the same loop, byte for byte"
    else
      bad "$case on $m: status $st, output differs from the host's"
      diff "$work/$case.$m.host" "$work/$case.$m.image" | head -20; tail -n 5 "$out.err" "$out.herr"
    fi
    if [ "$sim" != - ]; then
      awk '/^formica-fw report/{p=1} p{print} p&&/^ok$/{exit}' "$work/$case.$m.image" >"$work/$case.$m.first"
      if cmp -s "$work/$case.$m.first" "$root/firmware/expected/$sim.report"; then
        ok "$case on $m: its report = firmware/expected/$sim.report (firmware-sim, fw-input)"
      else
        bad "$case on $m: its report differs from firmware/expected/$sim.report"
        diff "$root/firmware/expected/$sim.report" "$work/$case.$m.first" | head -10
      fi
    fi
    fb=""
    if grep -q '^# ready .* fallback ' "$out"; then
      fb=" fallback"
      if grep -q "^model $fallback_model\$" "$out"; then ok "$case on $m: fallback, decided with $fallback_model"; else bad "$case on $m: fallback without its decision"; fi
    elif [ "${case#fallback}" != "$case" ]; then
      bad "$case on $m: no fallback"
    fi
    awk -v c="$case" -v m="$m" -v fb="$fb" '
      $1 == "#" && $2 == "decision" { n++; if ($4 > t) t = $4; if ($6 > s) s = $6; if ($4 + 0 > 0) r = $8 + $10 + $6; if (r > ram) ram = r }
      END { printf "# case %s machine %s tasks %d stack %d ram %d%s\n", c, m, t, s, ram, fb }' "$out" |
      tee -a "$work/case-lines"
  done
done <"$here/cases.txt"

step "budgets and instructions (T = 64)"
for m in netduinoplus2 microbit; do
  for c in "int8-small-r0 robot-w8a8" "best-small-r0 best-w8a8" "fallback-missing none"; do
    read -r case weights <<<"$c"
    out="$work/$case.$m.count"
    "$here/run.sh" --machine "$m" --elf "$here/build/$m.elf" --weights "$(wfile "$weights")" \
      --tasks "$root/firmware/inputs/small-r0.bin" --count >"$out" 2>/dev/null
    insns="$(awk '$2 == "insn_count" && $3 == "interval" && $4 == 0 { print $5 }' "$out")"
    stack="$(awk '$2 == "decision" { print $6 }' "$out")"
    ram="$(awk '$2 == "decision" { print $8 + $10 + $6 }' "$out")"
    echo "# measure $m $case tasks 64 insns_decide ${insns:-?} stack $stack ram $ram"
    if [ "$m" = netduinoplus2 ] && [ "$case" != fallback-missing ]; then
      if [ -n "$stack" ] && [ "$stack" -le 2048 ]; then ok "$m $case: decision stack $stack <= 2048 B"; else bad "$m $case: decision stack ${stack:-?} > 2048 B"; fi
      if [ -n "$ram" ] && [ "$ram" -le 16384 ]; then ok "$m $case: arena + scratch + stack $ram <= 16384 B"; else bad "$m $case: arena + scratch + stack ${ram:-?} > 16384 B"; fi
    fi
  done
done
# the ids image: formica-id from the ID blob, id-deal without one (RAM budget only: its decision
# stack is reported, docs/integration.md)
for c in "id-small-r0 id-w8a8" "id-deal-small-r0 none"; do
  read -r case weights <<<"$c"
  out="$work/$case.ids.count"
  "$here/run.sh" --machine netduinoplus2 --elf "$here/build/netduinoplus2-ids.elf" \
    --weights "$(wfile "$weights")" --tasks "$root/firmware/inputs/small-r0.bin" --count >"$out" 2>/dev/null
  insns="$(awk '$2 == "insn_count" && $3 == "interval" && $4 == 0 { print $5 }' "$out")"
  stack="$(awk '$2 == "decision" { print $6 }' "$out")"
  ram="$(awk '$2 == "decision" { print $8 + $10 + $6 }' "$out")"
  echo "# measure netduinoplus2-ids $case tasks 64 insns_decide ${insns:-?} stack $stack ram $ram"
  if [ -n "$ram" ] && [ "$ram" -le 16384 ]; then ok "netduinoplus2-ids $case: arena + scratch + stack $ram <= 16384 B"; else bad "netduinoplus2-ids $case: arena + scratch + stack ${ram:-?} > 16384 B"; fi
done
# T = 4096 streams within 64 KiB: arena + scratch + the decision's stack (the task list is the
# caller's, here the frame buffer)
big="$(awk '$3 == "int8-large-r0" && $5 == "netduinoplus2" { print $11 }' "$work/case-lines")"
if [ -n "$big" ] && [ "$big" -le 65536 ]; then ok "netduinoplus2 int8-large-r0: arena + scratch + stack $big <= 65536 B at T = 4096"; else bad "netduinoplus2 int8-large-r0: arena + scratch + stack ${big:-?} > 65536 B"; fi
echo "== firmware-c: done in $((SECONDS - t0)) s"
echo "firmware-c: $passed passed, $failed failed"
[ "$failed" = 0 ]
