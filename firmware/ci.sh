#!/usr/bin/env bash
# The firmware's CI (called by the root .ci/run; docs/firmware.md, "CI"):
#   setup; fmt; clippy (image for thumbv7em-none-eabihf, host crates); host unit tests;
#   for every case of inputs/cases.txt: the host report of the same core code (fw-input, and
#   firmware-sim for the int8 cases) equals expected/<case>.report (golden), and ONE image
#   per profile, its weights written into their own flash region and the tasks message sent
#   as a frame over the UART, sends that report byte for byte (a refused message: a status
#   frame with it; refused weights: the fallback's decision, and it says "fallback"); a
#   stream of bad frames gets status frames and the previous decision stands; the measured
#   cases meet the memory and instruction budgets of issue 5; a panic and a fault exit 1;
#   the linker refuses an image too big for its part.
# Ends with "firmware: N passed, M failed"; exits non-zero if anything failed.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
cd "$here"
passed=0 failed=0
ok() { passed=$((passed + 1)); echo "ok   $*"; }
bad() { failed=$((failed + 1)); echo "FAIL $*"; }
check() { local what="$1"; shift; if "$@"; then ok "$what"; else bad "$what"; fi; }
step() { echo "== firmware: $*"; }
t0=$SECONDS

step setup
./setup.sh || { echo "FAIL setup"; echo "firmware: 0 passed, 1 failed"; exit 1; }
host="$(rustc -vV | sed -n 's/^host: //p')"
bin="$CARGO_TARGET_DIR/$host/release"

step "fmt, clippy, host tests"
check "cargo fmt --check" cargo fmt --check -p formica-firmware -p formica-fw-report -p formica-fw-tools
check "clippy image (thumbv7em-none-eabihf)" cargo clippy --release --quiet -- -D warnings
check "clippy ids image (thumbv7em-none-eabihf)" cargo clippy --release --quiet --features ids -- -D warnings
check "clippy host crates" cargo clippy --release --quiet -p formica-fw-report \
  -p formica-fw-tools --target "$host" --all-targets -- -D warnings
check "cargo test (report, tools)" cargo test --release --quiet -p formica-fw-report \
  -p formica-fw-tools --target "$host"
check "build fw-input" cargo build --release --quiet -p formica-fw-tools --target "$host"

# Budgets of issue 5 for the measured cases: key, limit.
budgets() {
  case "$1" in
    # 64 KiB of flash at T = 64 (the image, and with its weights); RAM: statics + painted
    # stack, and at T = 4096 without the received task list (docs/firmware.md, "Measurements")
    small-r0) echo "flash_image 65536"; echo "ram_total 16384"; echo "insns_decide 1000000" ;;
    large-r0) echo "ram_total_less_tasks 65536" ;;
    int8-small-r0 | best-small-r0)
      echo "flash_image 65536"; echo "flash_total 65536"; echo "ram_total 16384"
      echo "insns_decide 1000000" ;;
    # formica-id: issue 15's budget and the image in 64 KiB (with its weights: a target below)
    id-small-r0 | id-deal-small-r0)
      echo "flash_image 65536"; echo "ram_total 16384"; echo "insns_decide 1000000" ;;
    int8-large-r0) echo "ram_total_less_tasks 65536" ;;
  esac
}
# Targets reported, not counted: the ids image and its weights together in 64 KiB at T = 64
# (missed: docs/firmware.md, "`formica-id`: the `ids` build").
targets() {
  case "$1" in
    id-small-r0) echo "flash_total 65536" ;;
  esac
}
wfile() {
  if [ -f "inputs/$1.fmw" ]; then echo "inputs/$1.fmw"; else echo "../firmware-c/inputs/$1.fmw"; fi
}

# firmware-sim (root workspace) for the int8 cases, when built: $FIRMWARE_SIM or the target
# dir's release/firmware-sim. Without it the image is still compared with fw-input (same core
# code) and with the committed reports, which regen.sh takes from firmware-sim.
fsim="${FIRMWARE_SIM:-$CARGO_TARGET_DIR/release/firmware-sim}"
[ -x "$fsim" ] || { echo "note: no firmware-sim at $fsim: int8 cases compared with fw-input and expected/ only"; fsim=""; }

mkdir -p "$CARGO_TARGET_DIR/fw-measure"
step "cases (inputs/cases.txt)"
while read -r case profile model input weights status measure image; do
  case "$case" in ''|'#'*) continue ;; esac
  want="expected/$case.report"
  cap=4096; [ "$profile" = small ] && cap=64
  wopt=()
  [ "$weights" != - ] && wopt=(--weights "$(wfile "$weights")")
  hs=0
  # fw-input has no ID blobs (its core is the robot images'): int8-id is firmware-sim's alone
  if [ "$model" != int8-id ]; then
    "$bin/fw-input" report --model "$model" ${wopt[@]+"${wopt[@]}"} --capacity "$cap" \
      "inputs/$input.bin" >"$CARGO_TARGET_DIR/host.report" || hs=$?
    if [ "$hs" = "$status" ] && cmp -s "$CARGO_TARGET_DIR/host.report" "$want"; then
      ok "$case: host report = $want (status $hs)"
    else
      bad "$case: host report (status $hs, want $status) differs from $want: the core's decisions changed? (firmware/regen.sh regenerates, deliberately)"
      diff "$want" "$CARGO_TARGET_DIR/host.report" | head -20
    fi
  fi
  if [ "${model%-id}" = int8 ] && [ -n "$fsim" ]; then
    ss=0
    ids=(); [ "$model" = int8-id ] && ids=(--ids)
    "$fsim" report --weights "$(wfile "$weights")" --act-bits 8 --capacity "$cap" \
      ${ids[@]+"${ids[@]}"} "inputs/$input.bin" >"$CARGO_TARGET_DIR/sim.report" 2>/dev/null || ss=$?
    check "$case: firmware-sim report = $want (status $ss)" \
      test "$ss" = "$status" -a "$(cat "$CARGO_TARGET_DIR/sim.report")" = "$(cat "$want")"
  fi
  out="$CARGO_TARGET_DIR/fw-measure/$case.out"
  is=0
  iw=(--weights none)
  [ "$weights" != - ] && iw=(--weights "$(wfile "$weights")")
  if [ "$measure" = 1 ]; then
    ./measure.sh --profile "$profile" --model "$model" "${iw[@]}" \
      --input "inputs/$input.bin" >"$out" 2>"$out.err" || is=$?
    sed -n 's/^report //p' "$out" >"$CARGO_TARGET_DIR/image.out"
  else
    ./run.sh --profile "$profile" --model "$model" "${iw[@]}" \
      --input "inputs/$input.bin" >"$out" 2>"$out.err" || is=$?
    cp "$out" "$CARGO_TARGET_DIR/image.out"
  fi
  grep -v -e '^#' -e '^kept ' "$CARGO_TARGET_DIR/image.out" >"$CARGO_TARGET_DIR/image.report"
  case "$image" in
    =) iwant="$want" ;;
    fallback:*) iwant="expected/${image#fallback:}.report" ;;
    *) iwant="" ;;
  esac
  if [ "$is" != 0 ]; then
    bad "$case: image ($profile) exit status $is"; tail -20 "$out.err"
  elif [ -n "$iwant" ] && cmp -s "$CARGO_TARGET_DIR/image.report" "$iwant"; then
    ok "$case: one $profile image, weights ${weights/#-/none} in their region, tasks over the UART: sends $iwant byte for byte"
  elif [ "$image" = frame ] && grep -q '^error frame: ' "$CARGO_TARGET_DIR/image.report" &&
    grep -q '^kept none$' "$CARGO_TARGET_DIR/image.out"; then
    ok "$case: one $profile image refuses the frame (status frame, $(grep '^error frame: ' "$CARGO_TARGET_DIR/image.report"))"
  else
    bad "$case: the $profile image's output differs from ${iwant:-a frame refusal}"
    diff "${iwant:-/dev/null}" "$CARGO_TARGET_DIR/image.report" | head -20
  fi
  if [ "$model" != amf-noshift ]; then
    fb=amf-paper; case "$model" in int8-id | id-deal) fb=id-deal ;; esac
    if [ "$weights" = - ] || [ "${image#fallback:}" != "$image" ]; then
      check "$case: the image says it decides with the fallback" grep -q "^# ready model $fb fallback " "$out"
    else
      learned=formica-w8a8; [ "$model" = int8-id ] && learned=formica-id-w8a8
      check "$case: the image decides with its weights" grep -q "^# ready model $learned weights ok\$" "$out"
    fi
  fi
  if [ "$measure" = 1 ]; then
    grep -v '^report ' "$out" | sed "s/^/  $case: /"
    while read -r key limit; do
      v="$(awk -v k="$key" '$1 == k { print $2 }' "$out")"
      check "$case: $key = ${v:-?} <= $limit" test -n "$v" -a "${v:-0}" -le "$limit"
    done < <(budgets "$case")
    while read -r key limit; do
      v="$(awk -v k="$key" '$1 == k { print $2 }' "$out")"
      [ -n "$v" ] && [ "$v" -gt "$limit" ] && echo "MISS $case: $key = $v > issue 5's target $limit (reported, not counted)"
    done < <(targets "$case")
  fi
done <inputs/cases.txt

step "a stream of bad frames (one small image, the golden weights)"
fmc="$CARGO_TARGET_DIR/release/fmc"
st=0
"$fmc" stream "$CARGO_TARGET_DIR/bad-frames.stream" tasks=inputs/small-r0.bin \
  tasks-badcrc=inputs/small-r5.bin garbage=7 nan=inputs/small-r11.bin:3 too-long=50000 \
  unknown-kind tasks=inputs/bad-reward.bin tasks=inputs/small-r5.bin end &&
  ./run.sh --profile small --weights inputs/robot-w8a8.fmw \
    --tasks "$CARGO_TARGET_DIR/bad-frames.stream" >"$CARGO_TARGET_DIR/bad-frames.out" 2>&1 || st=$?
f="$CARGO_TARGET_DIR/bad-frames.out"
# the reports, in order, are those of small-r0 and small-r5; every refusal keeps small-r0's decision
awk '/^formica-fw report 1$/ { n++; p = 1 } p && !/^kept / { print > (FILENAME ".r" n) } /^(ok|kept .*)$/ { p = 0 }' "$f"
kept="kept $(grep '^chosen ' expected/int8-small-r0.report)"
if [ "$st" = 0 ] && cmp -s "$f.r1" expected/int8-small-r0.report && cmp -s "$f.r$(grep -c '^formica-fw report 1$' "$f")" expected/int8-small-r5.report &&
  [ "$(grep -c '^error ' "$f")" = 6 ] && [ "$(grep -c "^$kept\$" "$f")" = 6 ]; then
  ok "bad frames: 6 status frames ($(grep '^error ' "$f" | cut -d: -f1 | sort | uniq -c | tr -s ' ' | tr '\n' ';')) each keeping the previous decision; the reports equal int8-small-r0 and -r5"
else
  bad "bad frames: status $st"; grep -v '^# insn' "$f" | head -40
fi
rm -f "$f".r*

step "failure paths"
for t in panic fault; do
  st=0
  ./run.sh --profile small --selftest "$t" >"$CARGO_TARGET_DIR/selftest.out" 2>&1 || st=$?
  want="panic: panicked at"; [ "$t" = fault ] && want="hard fault at pc"
  if [ "$st" = 1 ] && grep -q "^$want" "$CARGO_TARGET_DIR/selftest.out"; then
    ok "selftest-$t: exit status 1 and \"$want …\""
  else
    bad "selftest-$t: exit status $st"; tail -5 "$CARGO_TARGET_DIR/selftest.out"
  fi
done
step "id-deal on the Cortex-M4F"
st=0
./run.sh --profile small --model greedy --selftest deal >"$CARGO_TARGET_DIR/selftest.out" 2>&1 || st=$?
if [ "$st" = 0 ] && grep -q "^# id-deal reference order: equal" "$CARGO_TARGET_DIR/selftest.out"; then
  ok "selftest-deal: the reference deal order equals the x86-64 one"
else
  bad "selftest-deal: exit status $st"; tail -5 "$CARGO_TARGET_DIR/selftest.out"
fi
if FW_MEMORY=memory/too-small.x cargo build --release --quiet >"$CARGO_TARGET_DIR/link.out" 2>&1; then
  bad "the T = 4096 image linked into a 48 KiB-RAM part (memory/too-small.x)"
elif grep -qE "will not fit in region 'RAM'|FW_MIN_STACK" "$CARGO_TARGET_DIR/link.out"; then
  ok "the linker refuses the T = 4096 image in a 48 KiB-RAM part"
else
  bad "memory/too-small.x: build failed for another reason"; tail -10 "$CARGO_TARGET_DIR/link.out"
fi

echo "== firmware: done in $((SECONDS - t0)) s"
echo "firmware: $passed passed, $failed failed"
[ "$failed" = 0 ]
