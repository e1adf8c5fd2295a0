#!/usr/bin/env bash
# formica-c's checks (called by test.sh; docs/integration.md):
#   the header include/formica.h is what cbindgen makes of src/ (--write rewrites it);
#   the host staticlib links into tests/c/test_decide.c, built with the host cc, whose
#   self-test passes and whose reports for committed firmware cases equal
#   firmware/expected/ byte for byte (the learned model and the fallback).
# Ends with "formica-c: N passed, M failed"; exits non-zero if anything failed.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
passed=0 failed=0
ok() { passed=$((passed + 1)); echo "ok   $*"; }
bad() { failed=$((failed + 1)); echo "FAIL $*"; }
bash "$root/firmware-c/setup.sh" >/dev/null || { echo "FAIL setup"; echo "formica-c: 0 passed, 1 failed"; exit 1; }

gen="$(mktemp -d)"
trap 'rm -rf "$gen"' EXIT
if (cd "$here" && cbindgen --quiet --config cbindgen.toml --crate formica-c --output "$gen/formica.h" .) 2>"$gen/cbindgen.err"; then
  if [ "${1:-}" = --write ]; then cp "$gen/formica.h" "$here/include/formica.h"; fi
  if cmp -s "$gen/formica.h" "$here/include/formica.h"; then
    ok "include/formica.h = cbindgen of src/ (no drift)"
  else
    bad "include/formica.h drifted from src/: run formica-c/check.sh --write and commit it"
    diff "$here/include/formica.h" "$gen/formica.h" | head -20
  fi
else
  bad "cbindgen failed"; tail -5 "$gen/cbindgen.err"
fi

if cargo build --release --quiet -p formica-c --lib --manifest-path "$root/Cargo.toml"; then
  ok "host staticlib"
else
  bad "host staticlib"
fi
for t in thumbv7em-none-eabihf thumbv6m-none-eabi; do
  for f in panic-handler panic-handler,ids; do
    if cargo clippy --release --quiet -p formica-c --lib --target "$t" --no-default-features \
      --features "$f" --manifest-path "$root/Cargo.toml" -- -D warnings; then
      ok "clippy -D warnings, $t (staticlib features $f)"
    else
      bad "clippy -D warnings, $t (features $f)"
    fi
  done
done
lib="$target/release/libformica.a"
exe="$gen/test_decide"
if cc -std=c11 -O1 -Wall -Wextra -Werror -DFORMICA_IDS -I "$here/include" "$here/tests/c/test_decide.c" \
  "$lib" -lpthread -ldl -lm -o "$exe"; then
  ok "tests/c/test_decide.c compiles (-Wall -Wextra -Werror) and links libformica.a"
  if "$exe"; then ok "C self-test"; else bad "C self-test"; fi
  fw="$root/firmware"
  for c in "int8-small-r0 robot-w8a8 small-r0" "best-small-r5 best-w8a8 small-r5" \
    "small-r0 - small-r0" "large-r0 - large-r0" "int8-large-r128 robot-w8a8 large-r128" \
    "id-small-r0 id-w8a8 small-r0 --id" "id-small-r11 id-w8a8 small-r11 --id" \
    "id-bad-roster id-w8a8 small-r0-id16 --id" "id-deal-small-r0 - small-r0 --id" \
    "id-deal-bad-roster - small-r0-id16 --id"; do
    read -r case w input mode <<<"$c"
    wf=-; [ "$w" != - ] && wf="$fw/inputs/$w.fmw"
    if "$exe" ${mode:+"$mode"} "$wf" "$fw/inputs/$input.bin" >"$gen/$case.report" &&
      cmp -s "$gen/$case.report" "$fw/expected/$case.report"; then
      ok "C program's report for $case = firmware/expected/$case.report"
    else
      bad "C program's report for $case differs from firmware/expected/$case.report"
      diff "$fw/expected/$case.report" "$gen/$case.report" | head -10
    fi
  done
else
  bad "tests/c/test_decide.c did not compile or link"
fi
echo "formica-c: $passed passed, $failed failed"
[ "$failed" = 0 ]
