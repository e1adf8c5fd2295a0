#!/usr/bin/env bash
# Fuzzes the frame parser, the weight-blob parser and the C entry points (formica-fuzz, a
# seeded structure-aware mutator; docs/integration.md, "Fuzzing"). Not in CI at this size:
#   fuzz/run.sh [EXECS] [SEED]      default 10000000 executions per target, seed 1
#   fuzz/run.sh --smoke             20000 per target (what test.sh runs)
# Each target prints "formica-fuzz T: N executions, 0 crashes, ..."; a crash (a panic or a
# broken invariant) aborts with a non-zero status and the seed reproduces it.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
execs="${1:-10000000}" seed="${2:-1}"
[ "$execs" = --smoke ] && execs=20000
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
cargo build --release --quiet --manifest-path "$here/Cargo.toml"
for t in frame blob capi; do
  "$CARGO_TARGET_DIR/release/formica-fuzz" "$t" --execs "$execs" --seed "$seed"
done
