#!/usr/bin/env bash
# The test suite: every crate's unit and integration tests (release build, so the MILP, the
# trainer and the simulator run at speed), then the Cortex-M4F firmware under QEMU, the C
# interface (header drift, a host C program), the C firmware under QEMU and a fuzzing smoke.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
cargo test --workspace --release "$@"
bash firmware/ci.sh
bash formica-c/check.sh
bash firmware-c/ci.sh
bash fuzz/run.sh --smoke
